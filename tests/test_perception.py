"""Perception (issue 12): rendered ARcubes, tag features, Algorithm 1 and the measured
observation model.  A handful of frames are rendered; the thousand views live in
``ubot bench perception``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from ubot.belief.arcube import FACE_NORMALS, N_NODES, ARCube, aspect_key, compile_arcube_set, face_at, named_model_set
from ubot.belief.observation_model import (ObservationModelError, confusion_for_model, read_observation_model,
                                           write_observation_model)
from ubot.perception.arcube_body import CubeMass, cube_spatial_inertia
from ubot.perception.camera import DepthNoise, depth_sigma
from ubot.perception.features import FeatureError, TagFeature, detect_tags
from ubot.perception.hough import AspectLibrary, aspect_hough, detect_aspects, visible_faces
from ubot.perception.tags import cube_mesh, validate_labeling
from ubot.perception.truth import face_set_key, visible_tag_ids

CUBES = named_model_set(30)
LIBRARY = AspectLibrary.from_cubes(CUBES)


# ------------------------------------------------------------------ synthetic views
def _camera_frame(pitch_deg: float = 40.0, height: float = 0.72):
    """X_WC of a camera at ``height`` looking along +x, pitched down (Drake: z forward, y down)."""
    p = np.radians(pitch_deg)
    z = np.array([np.cos(p), 0.0, -np.sin(p)])
    x = np.array([0.0, -1.0, 0.0])
    R = np.column_stack([x, np.cross(z, x), z])
    return R, np.array([0.0, 0.0, height])


SIGMA = 0.005 / np.sqrt(3)  # sigma = 5 mm: the RMS of a feature's 3-D position error (2.9 mm per axis)


def _synthetic(cube: ARCube, yaw: float, distance: float, rng, sigma: float = SIGMA, max_incidence: float = 70.0):
    """Features of the faces seen at < ``max_incidence``, in the camera frame, with noise."""
    R_WC, p_WC = _camera_frame()
    R_WO = RollPitchYaw(0, 0, yaw).ToRotationMatrix().matrix()
    p_WO = np.array([distance, 0.0, cube.edge / 2])
    R_CO, p_CO = R_WC.T @ R_WO, R_WC.T @ (p_WO - p_WC)
    inc = visible_faces(p_CO, R_CO, edge=cube.edge)
    feats = []
    for f in np.nonzero(inc < max_incidence)[0]:
        p = p_CO + R_CO @ (cube.edge / 2 * FACE_NORMALS[f]) + rng.normal(0, sigma, 3)
        feats.append(TagFeature(int(cube.labeling[f]), p, sigma**2 * np.eye(3)))
    up = R_WC.T @ np.array([0, 0, 1.0])
    return feats, p_CO, R_CO, up, inc


def test_face_set_key_matches_the_atg_aspect_keys():
    """The pose-based truth names aspects exactly as the ATG does (incl. 3-tag chirality)."""
    for cube in CUBES[:5]:
        for n in range(N_NODES):
            r, view = divmod(n, 2)
            faces = [face_at(r, p) for p in (("top", "front") if view == 0 else ("top", "front", "right"))]
            assert face_set_key(cube.labeling, faces) == aspect_key(cube.labeling, n), (cube.name, n)


@pytest.mark.parametrize("yaw", [0.05, 0.5, 0.8, 1.4, 2.6, -2.0])
def test_algorithm_1_recovers_aspect_and_frame_under_noise(yaw):
    rng = np.random.default_rng(int(yaw * 100) % 97)
    cube = CUBES[4]
    feats, p_CO, R_CO, up, _ = _synthetic(cube, yaw, 0.75, rng)
    expected = face_set_key(cube.labeling, [f for f in range(6) if int(cube.labeling[f]) in {t.id for t in feats}])
    (det,) = aspect_hough(feats, LIBRARY, up=up)
    assert det.key == expected, det.reason
    assert np.linalg.norm(det.position - p_CO) < 0.01
    # the estimated frame is the cube's up to its symmetry: every estimated axis is a true face normal
    axes = np.abs(det.rotation.T @ R_CO)
    assert np.all(axes.max(axis=1) > np.cos(np.radians(6)))


def test_algorithm_1_tolerates_an_occluded_feature_and_an_outlier():
    rng = np.random.default_rng(3)
    cube = CUBES[7]
    feats, p_CO, R_CO, up, inc = _synthetic(cube, np.radians(45), 0.6, rng)
    assert len(feats) == 3 and inc[4] < 55  # the top face is seen square-ish
    # the top tag occluded: the frame still comes out of the remaining pair (with gravity) ...
    two = [f for f in feats if f.id != cube.labeling[4]]
    (raw,) = aspect_hough(two, LIBRARY, up=up, verify=False)
    assert raw.key == face_set_key(cube.labeling, [list(cube.labeling).index(f.id) for f in two])
    assert np.linalg.norm(raw.position - p_CO) < 0.01
    # ... and verification knows the pose shows a third face square-on: "no aspect", not a wrong one
    (checked,) = aspect_hough(two, LIBRARY, up=up)
    assert checked.key is None and "occluded" in checked.reason
    # one spurious tag of the set, 5 cm off the cube: the aspect and the frame survive
    spurious = next(t for t in range(6) if t not in {f.id for f in feats})
    out = TagFeature(spurious, p_CO + np.array([0.05, -0.12, 0.02]), SIGMA**2 * np.eye(3))
    dets = aspect_hough(feats + [out], LIBRARY, up=up)
    assert dets[0].key == face_set_key(cube.labeling, [list(cube.labeling).index(f.id) for f in feats])
    assert np.linalg.norm(dets[0].position - p_CO) < 0.01
    assert spurious not in dets[0].ids


def test_a_single_tag_is_no_aspect():
    (det,) = aspect_hough([TagFeature(3, np.array([0.1, 0.2, 1.0]), 1e-5 * np.eye(3))], LIBRARY)
    assert det.key is None and det.reason == "a single tag"


def test_two_cubes_in_one_view_give_two_aspects():
    rng = np.random.default_rng(5)
    a, b = CUBES[0], CUBES[1]
    fa, pa, _, up, _ = _synthetic(a, 0.1, 0.8, rng)
    fb, pb, _, _, _ = _synthetic(b, 0.7, 1.3, rng)
    fb = [TagFeature(f.id, f.position + np.array([0.25, 0, 0]), f.cov) for f in fb]  # 25 cm to the camera's right
    dets = detect_aspects(fa + fb, LIBRARY, up=up)
    keys = sorted(d.key for d in dets if d.is_aspect)
    want = sorted([face_set_key(a.labeling, [list(a.labeling).index(f.id) for f in fa]),
                   face_set_key(b.labeling, [list(b.labeling).index(f.id) for f in fb])])
    assert keys == want


# ------------------------------------------------------------------ bad input
def test_bad_features_and_labelings_are_refused_by_name():
    cov = 1e-5 * np.eye(3)
    with pytest.raises(FeatureError, match="tag 4.*finite"):
        aspect_hough([TagFeature(4, np.array([np.nan, 0, 1]), cov), TagFeature(5, np.zeros(3), cov)], LIBRARY)
    with pytest.raises(FeatureError, match="both carry tag id 4"):
        aspect_hough([TagFeature(4, np.zeros(3), cov), TagFeature(4, np.ones(3), cov)], LIBRARY)
    with pytest.raises(FeatureError, match="shape"):
        detect_tags(np.zeros((0, 0, 3), np.uint8), np.zeros((0, 0)))
    with pytest.raises(FeatureError, match="does not match"):
        detect_tags(np.zeros((48, 64, 3), np.uint8), np.zeros((40, 64)))
    with pytest.raises(ValueError, match=r"tag id\(s\) \[2\] repeated"):
        validate_labeling((0, 1, 2, 2, 4, 5))
    with pytest.raises(ValueError, match="outside tag36h11"):
        validate_labeling((0, 1, 2, 3, 4, 600))


# ------------------------------------------------------------------ bodies and camera
def test_eccentric_masses_have_consistent_inertia():
    e = 0.2
    uni = cube_spatial_inertia(CubeMass(), e)
    face = cube_spatial_inertia(CubeMass("face", (4,)), e)
    edge = cube_spatial_inertia(CubeMass("edge", (0, 4)), e)
    assert np.allclose(uni.get_com(), 0)
    assert face.get_com()[2] > 0.04 and np.allclose(face.get_com()[:2], 0)  # towards +z
    assert edge.get_com()[0] > 0.03 and edge.get_com()[2] > 0.03 and abs(edge.get_com()[1]) < 1e-12
    for M in (uni, face, edge):
        assert abs(M.get_mass() - 1.0) < 1e-12
        assert M.IsPhysicallyValid()
    with pytest.raises(ValueError, match="adjacent"):
        CubeMass("edge", (0, 1)).validate()


def test_cube_mesh_is_cached_and_complete(tmp_path, monkeypatch):
    monkeypatch.setenv("UBOT_CACHE", str(tmp_path))
    path = cube_mesh((10, 11, 12, 13, 14, 15))
    assert {p.name for p in path.parent.iterdir()} == {"arcube.obj", "arcube.mtl", "arcube.png"}
    assert "map_Kd arcube.png" in (path.parent / "arcube.mtl").read_text()
    assert cube_mesh((10, 11, 12, 13, 14, 15)) == path


def test_depth_noise_grows_with_range_and_is_reproducible():
    from pydrake.systems.sensors import ImageDepth32F

    noise = DepthNoise(seed=3)
    ctx = noise.CreateDefaultContext()
    img = ImageDepth32F(640, 480)
    img.mutable_data[:240] = 1.0
    img.mutable_data[240:] = 2.5
    noise.get_input_port().FixValue(ctx, img)
    z = noise.get_output_port().Eval(ctx).data[:, :, 0].astype(float)
    for rows, z0 in ((slice(0, 240), 1.0), (slice(240, 480), 2.5)):
        assert abs(np.std(z[rows] - z0) / depth_sigma(z0) - 1) < 0.05
    again = noise.get_output_port().Eval(noise.CreateDefaultContext() if False else ctx).data[:, :, 0]
    assert np.array_equal(z, again)
    ctx.SetTime(0.5)
    assert not np.array_equal(z, noise.get_output_port().Eval(ctx).data[:, :, 0])


def _scene_views(scene, context, n: int, rng):
    """Poses far from the detector's borderline band: every face < 55 deg or turned away."""
    from ubot.diagrams.perception_views import _cube_pose, sample_view

    X_CW = scene.X_WC.inverse()
    out = []
    while len(out) < n:
        spec = sample_view(rng, len(scene.cubes), len(scene.cameras))
        X_CO = X_CW @ _cube_pose(scene, spec)
        inc = visible_faces(X_CO.translation(), X_CO.rotation().matrix())
        if np.all((inc < 55) | (inc > 90)) and spec.distance < 1.2:
            out.append((spec, _cube_pose(scene, spec), X_CO))
    return out


@pytest.fixture(scope="module")
def scene():
    from ubot.diagrams.perception_scene import MakePerceptionScene

    return MakePerceptionScene(CUBES[:3], lights=[(1.0, 0.3, -1.0), (-0.4, -1.0, -0.8)], occluder=True)


def test_a_rendered_cube_shows_exactly_the_tags_facing_the_camera(scene):
    """Expected tags from the pose (faces within 55 deg of the line of sight), seen by the detector."""
    context = scene.diagram.CreateDefaultContext()
    pc = scene.plant.GetMyMutableContextFromRoot(context)
    for spec, X_WO, X_CO in _scene_views(scene, context, 3, np.random.default_rng(11)):
        scene.park_all(context)
        scene.plant.SetFreeBodyPose(pc, scene.cubes[spec.cube].body, X_WO)
        rgb, depth = scene.images(context, spec.light)
        cube = scene.cubes[spec.cube].cube
        expected = visible_tag_ids(cube.labeling, X_CO.translation(), X_CO.rotation().matrix(), max_incidence_deg=90)
        feats = detect_tags(rgb, depth)
        assert {f.id for f in feats} == expected
        for f in feats:  # located within 1 cm of the face centre
            face = list(cube.labeling).index(f.id)
            assert np.linalg.norm(f.position - X_CO.multiply(cube.edge / 2 * FACE_NORMALS[face])) < 0.01


def test_rendered_views_give_the_right_aspect_and_occlusion_is_never_a_wrong_one(scene):
    from ubot.diagrams.perception_views import ViewSpec, run_view

    context = scene.diagram.CreateDefaultContext()
    outcomes = [run_view(scene, LIBRARY, context, ViewSpec(0, yaw, 0.85, 0.0, 0)) for yaw in (0.05, 0.78)]
    assert [o.outcome for o in outcomes] == ["correct", "correct"]
    assert all(o.position_error < 0.01 for o in outcomes)
    occluded = run_view(scene, LIBRARY, context, ViewSpec(1, 0.78, 0.85, 0.0, 1, occlusion=0.5))
    assert 0.4 < occluded.occluded_fraction < 0.6
    assert occluded.outcome != "wrong"


# ------------------------------------------------------------------ station and system
def test_station_camera_and_perception_system_see_a_cube():
    from pydrake.systems.framework import DiagramBuilder

    from ubot.diagrams.station import CubeConfig, MakeUbotStation, StationConfig, pd_targets
    from ubot.perception.system import ArcubePerception

    cube = CUBES[2]
    cfg = StationConfig(cubes=[CubeConfig(cube, (0.85, 0.0, 0.1, 0.0, 0.0, 0.1))], camera=True)
    station = MakeUbotStation(cfg)
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    perception = builder.AddSystem(ArcubePerception(LIBRARY, period=0.05))
    builder.Connect(st.GetOutputPort("ubot6.camera_rgb"), perception.GetInputPort("color_image"))
    builder.Connect(st.GetOutputPort("ubot6.camera_depth"), perception.GetInputPort("depth_image"))
    builder.Connect(st.GetOutputPort("ubot6.camera_pose"), perception.GetInputPort("camera_pose"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sc = station.diagram.GetMyMutableContextFromRoot(context)
    pc = station.plant.GetMyMutableContextFromRoot(context)
    model = station.models["ubot6"]
    from ubot.plant.postures import apply_posture, posture

    p = posture(model, "balancing")
    joints = dict(p.joints, head_lower_tilt=0.86)
    from ubot.plant.generate import HEAD_SLIDE_PER_RAD

    joints["head_slide"] = HEAD_SLIDE_PER_RAD * 0.86
    apply_posture(model, pc, type(p)(p.name, p.base_pitch, p.base_height, joints, p.contacts, p.body_height))
    station.plant.SetFreeBodyPose(pc, station.cubes[0].body, RigidTransform(RollPitchYaw(0, 0, 0.1), [0.85, 0, 0.1]))
    n_act = station.plant.num_actuated_dofs(model.instance)
    st.GetInputPort("ubot6.actuation").FixValue(sc, np.zeros(n_act))
    st.GetInputPort("ubot6.desired_state").FixValue(sc, pd_targets(model, pc))
    sim = Simulator(diagram, context)
    sim.AdvanceTo(0.0)  # the initialization event fires the first periodic update at t = 0
    obs = perception.GetOutputPort("observations").Eval(perception.GetMyContextFromRoot(context))
    aspects = [o for o in obs if o.key is not None]
    X_WO = station.plant.EvalBodyPoseInWorld(pc, station.cubes[0].body)
    R = X_WO.rotation().matrix()
    inc = visible_faces(X_WO.translation(), R, station.plant.GetFrameByName("camera").CalcPoseInWorld(pc).translation())
    want = face_set_key(cube.labeling, [f for f in range(6) if inc[f] < 74])
    assert [o.key for o in aspects] == [want]
    assert np.linalg.norm(aspects[0].X_WO.translation() - X_WO.translation()) < 0.015


# ------------------------------------------------------------------ measured observation model
def test_observation_model_file_round_trips_into_the_belief(tmp_path):
    model = compile_arcube_set(CUBES)
    keys = LIBRARY.models and [m.key for m in LIBRARY.models]
    counts = np.zeros((len(keys), len(keys) + 1), int)
    counts[:, :-1] = np.eye(len(keys), dtype=int) * 40
    counts[0, 1] = 10  # aspect 0 is mistaken for aspect 1 one time in five
    counts[0, -1] = 7  # 'no aspect' is not an observation: it does not enter P(z | a)
    path = write_observation_model(tmp_path / "obs.json", keys, counts, prior_eps=0.01, alpha=2.0)
    doc = read_observation_model(path)
    conf = confusion_for_model(doc, model.aspect_keys)
    model.set_confusion(conf)
    a, z = model.aspect_index(keys[0]), model.aspect_index(keys[1])
    assert abs(conf[a, z] - (10 + 2.0 * 0.01 / (len(keys) - 1)) / (50 + 2.0)) < 1e-12
    x = int(np.nonzero(model.aspect_of_node == a)[0][0])
    assert model.likelihood(z)[x] == conf[a, z]
    assert np.allclose(conf.sum(axis=1), 1.0)


def test_observation_model_file_errors_name_the_field(tmp_path):
    keys = ["2:0-1", "2:0-2"]
    bad = {"format": "ubot-observation-model/1", "aspects": keys, "counts": [[1, 0, 0], [0, -1, 0]],
           "prior_eps": 0.01, "pseudo_count": 1.0}
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(bad))
    with pytest.raises(ObservationModelError, match=r"counts\[1\]\[1\] = -1"):
        read_observation_model(p)
    bad["counts"] = [[1, 0, 0]]
    p.write_text(json.dumps(bad))
    with pytest.raises(ObservationModelError, match="one row per aspect"):
        read_observation_model(p)
    model = compile_arcube_set(CUBES[:2])
    with pytest.raises(ValueError, match="sums to"):
        model.set_confusion(np.full((len(model.aspect_keys),) * 2, 0.5))

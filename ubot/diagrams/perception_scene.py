"""Scenes for perception: ARcubes on the floor seen by uBot-6's head camera.

``head_camera_pose`` places the camera where uBot-6's head puts it when balancing with the
head tilted down by ``tilt`` (the lower tilt joint, with its coupled slide, Fig. 3.2), from
the plant's own kinematics.  ``MakePerceptionScene`` builds a plant with the floor, the cubes
(free bodies, textured) and an optional occluding box, a VTK renderer per light direction
and one ``RgbdSensor`` per renderer at that pose, plus a small label-only camera used to
measure how much of a cube an occluder hides.  Nothing is simulated: views are set by
writing body poses into the context and evaluating a camera's ports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, PerceptionProperties, RenderLabel, Rgba
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from ..belief.arcube import ARCube
from ..perception.arcube_body import AddArcube, ArcubeBody, CubeMass
from ..perception.camera import XTION, CameraModel, DepthNoise, MakeHeadCamera, add_renderer
from ..plant.build import AddGround, AddUbot, plant_config
from ..plant.postures import apply_posture, posture

__all__ = ["draw_camera_frustum", "head_camera_pose", "random_light_directions", "PerceptionScene", "MakePerceptionScene", "OCCLUDER_LABEL",
           "PERCEPTION_TILT", "HOLD_TILT"]

OCCLUDER_LABEL = 7
#: head lower tilt for looking at cubes 0.5-1.5 m ahead [rad] (down is positive): the optical axis
#: then points 41 deg below the horizon and the 45 deg vertical field spans the floor from 0.4 to 1.6 m.
#: The benchmark poses the camera kinematically: holding this tilt against gravity would take
#: 0.8 N m, above the lower tilt motor's 0.6 N m (Table 3.2).  What a view shows depends on the
#: camera's position relative to the cube, not on its tilt, so the measured rates carry over.
PERCEPTION_TILT = 0.86
#: a lower tilt the head motor holds while balancing (0.40 N m of its 0.6 N m with the coupled
#: slide's load; at 0.5 rad, 0.47 N m, it sagged to the joint limit within 0.6 s in the contact
#: simulation; its PD sags a further 2 deg under the load): the camera looks ~16 deg down
HOLD_TILT = 0.4


def random_light_directions(rng: np.random.Generator, k: int) -> list[np.ndarray]:
    """``k`` directional lights from random azimuths, 25-80 deg above the horizon (pointing down)."""
    out = []
    for _ in range(k):
        az, el = rng.uniform(-np.pi, np.pi), np.radians(rng.uniform(25, 80))
        out.append(-np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]))
    return out


def head_camera_pose(variant: str = "ubot6", tilt: float = PERCEPTION_TILT) -> RigidTransform:
    """X_WC of the head camera when balancing at the origin, facing +x, head tilted by ``tilt``."""
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(1e-3)
    model = AddUbot(plant, variant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    p = posture(model, "balancing")
    lo, hi = model.spec.joint("head_lower_tilt").range_rad
    if not lo <= tilt <= hi:
        raise ValueError(f"head tilt {tilt} rad outside head_lower_tilt's range [{lo:.2f}, {hi:.2f}]")
    joints = dict(p.joints)
    joints["head_lower_tilt"] = tilt
    if variant == "ubot6":
        from ..plant.generate import HEAD_SLIDE_PER_RAD

        joints["head_slide"] = HEAD_SLIDE_PER_RAD * tilt
    apply_posture(model, context, type(p)(p.name, p.base_pitch, p.base_height, joints, p.contacts, p.body_height))
    return plant.GetFrameByName("camera", model.instance).CalcPoseInWorld(context)


@dataclass
class PerceptionScene:
    diagram: object
    plant: object
    scene_graph: object
    cubes: list[ArcubeBody]
    occluder: object | None  # RigidBody
    cameras: list  # RgbdSensor per light
    noise: list  # DepthNoise per light
    label_camera: object
    X_WC: RigidTransform
    camera: CameraModel = XTION
    lights: list = field(default_factory=list)

    PARK = np.array([0.0, 0.0, -20.0])  # out of sight, below the floor

    def park_all(self, context) -> None:
        pc = self.plant.GetMyMutableContextFromRoot(context)
        for i, c in enumerate(self.cubes):
            self.plant.SetFreeBodyPose(pc, c.body, RigidTransform(self.PARK + [3.0 * i, 0, 0]))
        if self.occluder is not None:
            self.plant.SetFreeBodyPose(pc, self.occluder, RigidTransform(self.PARK + [0, 5.0, 0]))

    def images(self, context, light: int = 0):
        """(rgb (H, W, 3) uint8, noisy depth (H, W) float32 m, label (H, W)) of camera ``light``."""
        cam = self.cameras[light]
        cc = cam.GetMyContextFromRoot(context)
        rgb = np.array(cam.color_image_output_port().Eval(cc).data[:, :, :3])
        nc = self.noise[light].GetMyContextFromRoot(context)
        depth = np.array(self.noise[light].get_output_port().Eval(nc).data[:, :, 0])
        return rgb, depth

    def label_image(self, context) -> np.ndarray:
        cc = self.label_camera.GetMyContextFromRoot(context)
        return np.array(self.label_camera.label_image_output_port().Eval(cc).data[:, :, 0])


def MakePerceptionScene(cubes: list[ARCube], lights=((1.0, 0.3, -1.0),), occluder: bool = False,
                        seed: int = 0, X_WC: RigidTransform | None = None,
                        masses: list[CubeMass] | None = None, meshcat=None) -> PerceptionScene:
    """Floor, ``cubes`` (parked out of sight until posed), the head camera; one renderer and
    camera per entry of ``lights`` (world directions of a directional light).  With ``meshcat``,
    a ``MeshcatVisualizer`` shows the scene and :func:`draw_camera_frustum` the camera."""
    if not cubes:
        raise ValueError("MakePerceptionScene: no cubes")
    if not lights:
        raise ValueError("MakePerceptionScene: at least one light direction is needed")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config(1e-3), builder)
    AddGround(plant, 1.0)
    bodies = [AddArcube(plant, c, f"cube{i}_{c.name}", None if masses is None else masses[i], label=20 + i)
              for i, c in enumerate(cubes)]
    occ_body = None
    if occluder:
        inst = plant.AddModelInstance("occluder")
        occ_body = plant.AddRigidBody("occluder", inst, SpatialInertia.SolidBoxWithMass(1.0, 0.05, 0.4, 0.4))
        g = GeometryInstance(RigidTransform(), Box(0.05, 0.4, 0.4), "occluder_visual")
        illus = IllustrationProperties()
        illus.AddProperty("phong", "diffuse", Rgba(0.35, 0.45, 0.6, 1.0))
        g.set_illustration_properties(illus)
        perc = PerceptionProperties()
        perc.AddProperty("phong", "diffuse", Rgba(0.35, 0.45, 0.6, 1.0))
        perc.AddProperty("label", "id", RenderLabel(OCCLUDER_LABEL))
        g.set_perception_properties(perc)
        plant.RegisterVisualGeometry(occ_body, g)
    plant.Finalize()
    X_WC = head_camera_pose() if X_WC is None else X_WC
    world = scene_graph.world_frame_id()
    cams, noises = [], []
    for k, d in enumerate(lights):
        name = add_renderer(scene_graph, f"vtk{k}", light_direction=d)
        cam = builder.AddNamedSystem(f"camera{k}", MakeHeadCamera(world, X_WC, XTION, name))
        builder.Connect(scene_graph.get_query_output_port(), cam.query_object_input_port())
        noise = builder.AddNamedSystem(f"depth_noise{k}", DepthNoise(XTION, seed=seed + k))
        builder.Connect(cam.depth_image_32F_output_port(), noise.get_input_port())
        cams.append(cam)
        noises.append(noise)
    small = CameraModel(160, 120)
    label_cam = builder.AddNamedSystem("label_camera", MakeHeadCamera(world, X_WC, small, "vtk0"))
    builder.Connect(scene_graph.get_query_output_port(), label_cam.query_object_input_port())
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration, prefix="scene"))
        draw_camera_frustum(meshcat, X_WC, XTION)
    diagram = builder.Build()
    return PerceptionScene(diagram, plant, scene_graph, bodies, occ_body, cams, noises, label_cam, X_WC,
                           lights=[np.asarray(d, float) for d in lights])


def draw_camera_frustum(meshcat, X_WC: RigidTransform, camera: CameraModel = XTION, depth: float = 1.8,
                        path: str = "camera_frustum") -> None:
    """The camera's field of view as line segments in MeshCat, out to ``depth`` metres."""
    from pydrake.geometry import Rgba

    hx, hy = np.tan(np.radians(camera.fov_deg[0]) / 2), np.tan(np.radians(camera.fov_deg[1]) / 2)
    corners_C = depth * np.array([[-hx, -hy, 1], [hx, -hy, 1], [hx, hy, 1], [-hx, hy, 1]])
    o = X_WC.translation()
    c = np.array([X_WC.multiply(p) for p in corners_C])
    start = np.column_stack([o, o, o, o, c[0], c[1], c[2], c[3]])
    end = np.column_stack([c[0], c[1], c[2], c[3], c[1], c[2], c[3], c[0]])
    meshcat.SetLineSegments(path, np.asfortranarray(start), np.asfortranarray(end), 2.0, Rgba(0.9, 0.2, 0.2, 1.0))

"""Perception as Drake systems, at their own slow periodic rate (not the plant's 1 kHz).

* :class:`ArcubePerception`: colour + depth image and the camera's pose in, the detected
  aspects out (an abstract port holding a list of :class:`ArcubeObservation`), recomputed every
  ``period`` seconds by a periodic unrestricted update and kept in the context's abstract
  state (so ``Simulator`` resets and diagram copies stay correct).
* :class:`FramePoseFromBodyPoses`: a frame's world pose from the plant's ``body_poses`` (the
  robot's own head pose; on the real robot it comes from odometry and the joint encoders).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from .camera import XTION, CameraModel
from .features import detect_tags
from .hough import AspectDetection, AspectLibrary, detect_aspects

__all__ = ["ArcubeObservation", "ArcubePerception", "FramePoseFromBodyPoses", "perceive"]


@dataclass
class ArcubeObservation:
    """One object hypothesis of a frame: the aspect (None: "no aspect") and the world pose."""

    key: str | None
    ids: tuple[int, ...]
    X_WO: RigidTransform
    score: float
    reason: str
    time: float
    camera_position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # p_WC of the frame
    camera_heading: float = float("nan")  # rad, the optical axis's direction in the floor plane
    #: ((tag id, (x, y, z) world [m]), ...): where the camera saw each tag the aspect explains
    tag_positions: tuple = ()


def perceive(rgb, depth, X_WC: RigidTransform, library: AspectLibrary, camera: CameraModel = XTION,
             time: float = 0.0) -> list[ArcubeObservation]:
    """The plain function behind :class:`ArcubePerception` (for notebooks and tests)."""
    feats = detect_tags(rgb, depth, camera)
    R_WC = X_WC.rotation().matrix()
    dets: list[AspectDetection] = detect_aspects(feats, library, up=R_WC.T @ np.array([0.0, 0.0, 1.0]))
    ahead = R_WC[:, 2]
    heading = float(np.arctan2(ahead[1], ahead[0]))
    out = []
    for d in dets:
        X_CO = RigidTransform(_proper(d.rotation), d.position)
        out.append(ArcubeObservation(d.key, d.ids, X_WC @ X_CO, d.score, d.reason, time, X_WC.translation().copy(),
                                     heading, _tag_positions(feats, d, X_WC)))
    return out


def _tag_positions(feats, d: AspectDetection, X_WC: RigidTransform) -> tuple:
    """The world positions of the tags ``d`` explains; of two tags with one id (two cubes in the
    frame), the one nearer the detection's centre."""
    out = []
    for i in d.ids:
        seen = [f.position for f in feats if f.id == i]
        if seen:
            p = min(seen, key=lambda q: float(np.linalg.norm(np.asarray(q) - d.position)))
            out.append((int(i), tuple(float(v) for v in X_WC @ np.asarray(p, float))))
    return tuple(out)


def _proper(R: np.ndarray):
    from pydrake.math import RotationMatrix

    U, _, Vt = np.linalg.svd(R)
    return RotationMatrix(U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt)


class ArcubePerception(LeafSystem):
    """Detect ARcube aspects every ``period`` seconds.

    Inputs: ``color_image`` (ImageRgba8U), ``depth_image`` (ImageDepth32F, metres),
    ``camera_pose`` (RigidTransform X_WC).  Outputs: ``observations`` (list of
    :class:`ArcubeObservation`, the latest frame's; empty before the first or when nothing is
    seen) and ``frame_time`` (1: when that frame was taken; -1 before the first), so that a
    consumer can tell "a new frame saw nothing" from "no new frame yet".
    """

    def __init__(self, library: AspectLibrary, period: float = 0.5, camera: CameraModel = XTION):
        super().__init__()
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"ArcubePerception: period = {period} s must be positive")
        self._library, self._camera = library, camera
        self._color = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F(camera.width, camera.height)))
        self._pose = self.DeclareAbstractInputPort("camera_pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareAbstractState(AbstractValue.Make((-1.0, [])))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        held = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("observations", lambda: AbstractValue.Make([]), self._output,
                                       prerequisites_of_calc=held)
        self.DeclareVectorOutputPort("frame_time", 1, self._output_time, prerequisites_of_calc=held)

    def _update(self, context, state):
        rgb = self._color.Eval(context).data[:, :, :3]
        depth = self._depth.Eval(context).data[:, :, 0]
        obs = perceive(rgb, depth, self._pose.Eval(context), self._library, self._camera, context.get_time())
        state.get_mutable_abstract_state(int(self._state)).set_value((context.get_time(), obs))

    def _output(self, context, output):
        output.set_value(list(context.get_abstract_state(int(self._state)).get_value()[1]))

    def _output_time(self, context, output):
        output.SetAtIndex(0, context.get_abstract_state(int(self._state)).get_value()[0])


class FramePoseFromBodyPoses(LeafSystem):
    """``X_WF`` of a frame fixed in a body: input ``body_poses`` (the plant's), output ``pose``."""

    def __init__(self, body_index, X_BF: RigidTransform):
        super().__init__()
        self._index, self._X_BF = int(body_index), RigidTransform(X_BF)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, output):
        output.set_value(self._poses.Eval(context)[self._index] @ self._X_BF)

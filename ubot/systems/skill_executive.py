"""The skill executive: the decision system's commands in, the robot's skills and the camera's
observations out (Sec. 5.2.1, 5.3.2), with the ports of
:class:`~ubot.systems.abp_decision.AtgWorldSystem` so a planner cannot tell the two worlds apart.

Inputs: ``action`` (:class:`~ubot.systems.abp_decision.ActionCommand`), ``orbit_status``
(:class:`~ubot.systems.orbit.SkillStatus`), ``manipulation_status``
(:class:`~ubot.systems.manipulation.ManipulationStatus`), ``observations`` (the perception system's list of
:class:`~ubot.perception.system.ArcubeObservation`) and ``frame_time`` (when that frame was taken).  Outputs: ``orbit_request``
(:class:`~ubot.systems.orbit.OrbitRequest`), ``manipulation_request``
(:class:`~ubot.systems.manipulation.ManipulationRequest`: range, bearing and height of the cube
the camera last located), ``observation`` (``{hypothesis: aspect index or
None}``) and ``skill_done`` (:class:`~ubot.systems.abp_decision.SkillStatus`).

A command starts its skill; when the skill reports done, the executive waits for the first
camera frame taken after that moment and publishes its aspect as the observation, then
the skill as done.  The orbit radius is the horizontal distance from the camera to the cube
the camera last located, plus the camera's lead over the axle (from the kinematics).  A manual
skill (PUSH, LIFT, FLIP) asked for off square first orbits to the square view in front of the
nearest face (from a diagonal view -45 deg, as the ATG's model of those actions has it,
:mod:`ubot.belief.arcube`; the angle from the camera's pose estimate, :func:`square_offset`),
takes the cube's range and bearing from the next frame, then acts.
A skill that reports a failure, or one not in :data:`BUILT_SKILLS`, ends the episode with
``failed`` set, never with an invented outcome.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from .abp_decision import ActionCommand, SkillStatus as DoneStatus
from .manipulation import MANUAL_SKILLS, ManipulationRequest, ManipulationStatus
from .orbit import OrbitRequest, SkillStatus as OrbitStatus

__all__ = ["SkillExecutive", "ExecutiveLog", "BUILT_SKILLS", "orbit_angle", "square_offset"]

BUILT_SKILLS = ("ORBIT", "PUSH", "LIFT", "FLIP")


SQUARE_TOL = math.radians(4.0)  # a manual skill starts without repositioning when this square to a face


def square_offset(R_WO: np.ndarray, to_camera: np.ndarray) -> float:
    """The orbit angle [rad] that turns the horizontal line of sight (cube to camera, ``to_camera``)
    onto the nearest side-face normal of the cube at ``R_WO``: orbiting by it leaves the robot in
    front of that face, square-on.  From a diagonal view that is -45 deg: the ATG's diagonal node
    (R, diagonal) is what an ORBIT+45 from (R, square) sees, and its manual actions act on R's front."""
    v = np.asarray(to_camera, float)[:2]
    v = v / np.linalg.norm(v)
    best = None
    for n in (R_WO[:, 0], -R_WO[:, 0], R_WO[:, 1], -R_WO[:, 1], R_WO[:, 2], -R_WO[:, 2]):
        h = n[:2]
        if np.linalg.norm(h) < 0.7:  # a face pointing up or down
            continue
        h = h / np.linalg.norm(h)
        angle = math.atan2(v[0] * h[1] - v[1] * h[0], float(v @ h))
        if best is None or abs(angle) < abs(best):
            best = angle
    if best is None:
        return 0.0
    # a diagonal view repositions by -45 deg, onto the face the ATG calls its front (Sec. 5.2.2)
    return float(best - math.pi / 2 if best > math.radians(40.0) else best)


def orbit_angle(action: str) -> float:
    """ORBIT+45k -> theta in [-pi, pi)."""
    k = int(action.split("+")[1])
    theta = math.remainder(math.radians(k), 2 * math.pi)
    return theta - 2 * math.pi if theta >= math.pi - 1e-9 else theta


@dataclass
class ExecutiveLog:
    executing: ActionCommand = field(default_factory=ActionCommand)
    finished: int = -1  # last sequence whose observation is published (-1: not even the first view, so the
    #: decision system, which waits for sequence 0, does not update on an empty observation)
    skill_end: float = math.nan  # when the executing skill reported done
    observation: dict = field(default_factory=dict)
    radius: float = 1.2
    bearing: float = 0.0  # rad, the located cube off the heading
    height: float = 0.25  # m, its centre above the floor
    failed: str = ""
    stage: str = ""  # a manual skill off square: "reposition" (an ORBIT), "await_view", then "act"
    reposition_end: float = math.nan
    square_offset: float = 0.0  # rad, the orbit that would face the located cube's nearest face square-on
    history: list = field(default_factory=list)  # (sequence, action, t_start, t_end, camera aspect key)


class SkillExecutive(LeafSystem):
    def __init__(self, model, hypothesis=0, period: float = 0.05, radius: float = 1.2, camera_lead: float = 0.0):
        """``camera_lead``: the camera's horizontal offset ahead of the wheel axle [m] in the posture
        the robot observes from (:func:`ubot.diagrams.skills.camera_lead`, from the kinematics)."""
        super().__init__()
        self._lead = float(camera_lead)
        self._model, self._h = model, hypothesis
        self._action = self.DeclareAbstractInputPort("action", AbstractValue.Make(ActionCommand()))
        self._orbit = self.DeclareAbstractInputPort("orbit_status", AbstractValue.Make(OrbitStatus()))
        self._manip = self.DeclareAbstractInputPort("manipulation_status", AbstractValue.Make(ManipulationStatus()))
        self._obs = self.DeclareAbstractInputPort("observations", AbstractValue.Make([]))
        self._frame_time = self.DeclareVectorInputPort("frame_time", 1)
        self._log = self.DeclareAbstractState(AbstractValue.Make(ExecutiveLog(radius=radius)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        held = {self.abstract_state_ticket(self._log)}
        self.DeclareAbstractOutputPort("orbit_request", lambda: AbstractValue.Make(OrbitRequest()), self._request,
                                       prerequisites_of_calc=held)
        self.DeclareAbstractOutputPort("manipulation_request", lambda: AbstractValue.Make(ManipulationRequest()),
                                       self._manip_request, prerequisites_of_calc=held)
        self.DeclareAbstractOutputPort("observation", lambda: AbstractValue.Make({}),
                                       lambda c, o: o.set_value(dict(self.log(c).observation)),
                                       prerequisites_of_calc=held)
        self.DeclareAbstractOutputPort("skill_done", lambda: AbstractValue.Make(DoneStatus()),
                                       lambda c, o: o.set_value(DoneStatus(self.log(c).finished)),
                                       prerequisites_of_calc=held)

    def log(self, context) -> ExecutiveLog:
        return context.get_abstract_state(int(self._log)).get_value()

    def _aspect(self, frames, log: ExecutiveLog) -> tuple[int | None, str | None]:
        keys = [o for o in frames if o.key is not None]
        if not keys:
            return None, None
        o = max(keys, key=lambda o: o.score)
        d = o.X_WO.translation()[:2] - o.camera_position[:2]
        if np.all(np.isfinite(d)):
            log.radius = float(np.linalg.norm(d) + self._lead)
            if math.isfinite(o.camera_heading):
                log.bearing = float(math.remainder(math.atan2(d[1], d[0]) - o.camera_heading, 2 * math.pi))
            log.height = float(o.X_WO.translation()[2])
            log.square_offset = square_offset(o.X_WO.rotation().matrix(), -d)
        try:
            return self._model.aspect_index(o.key), o.key
        except KeyError:  # an aspect no model of the set has: no observation
            return None, o.key

    def _update(self, context, state) -> None:
        log = replace(self.log(context))
        log.history = list(log.history)
        t = context.get_time()
        frames = self._obs.Eval(context)
        frame_time = float(self._frame_time.Eval(context)[0])  # -1 before the first frame
        cmd: ActionCommand = self._action.Eval(context)
        changed = False
        if log.finished < 0 and frame_time >= 0:  # the first view, before any action
            z, key = self._aspect(frames, log)
            log.observation, log.finished, changed = {self._h: z}, 0, True
            log.history.append((0, "VIEW", t, t, key))
        elif cmd.sequence > log.executing.sequence and cmd.type not in ("NONE", "DONE") and log.finished >= 0:
            if cmd.type not in BUILT_SKILLS:
                log.failed = f"skill {cmd.type} is not built in the physical world"
            log.executing, log.skill_end, changed = cmd, math.nan, True
            if cmd.type in MANUAL_SKILLS:  # Sec. 5.2.2's model: from a diagonal node, reposition first
                log.stage = "reposition" if abs(log.square_offset) > SQUARE_TOL else "act"
        if log.stage in ("reposition", "await_view") and not log.failed:
            st = self._orbit.Eval(context)
            if log.stage == "reposition" and st.id == log.executing.sequence and st.done:
                log.stage, log.reposition_end, changed = "await_view", st.t_end, True
            elif log.stage == "await_view" and frame_time > log.reposition_end:
                self._aspect(frames, log)  # the cube's range and bearing from in front of its face
                log.stage, changed = "act", True
        elif log.executing.sequence > log.finished and not log.failed:
            manual = log.executing.type in MANUAL_SKILLS
            st = self._manip.Eval(context) if manual else self._orbit.Eval(context)
            if st.id == log.executing.sequence and st.done and math.isnan(log.skill_end):
                log.skill_end, changed = st.t_end, True
                if st.failure:
                    log.failed = f"{log.executing.action} failed: {st.failure}"
            if not math.isnan(log.skill_end) and frame_time > log.skill_end:
                z, key = self._aspect(frames, log)
                log.observation = {self._h: z}
                log.finished = log.executing.sequence
                log.history.append((log.executing.sequence, log.executing.action, st.t_start, st.t_end, key))
                changed = True
        if changed:
            state.get_mutable_abstract_state(int(self._log)).set_value(log)

    def _manip_request(self, context, output) -> None:
        log = self.log(context)
        cmd = log.executing
        if cmd.type in MANUAL_SKILLS and log.stage == "act" and not log.failed:
            output.set_value(ManipulationRequest(cmd.sequence, cmd.type, log.radius, log.bearing, log.height))
        else:
            output.set_value(ManipulationRequest())

    def _request(self, context, output) -> None:
        log = self.log(context)
        cmd = log.executing
        if cmd.type == "ORBIT" and not log.failed:
            output.set_value(OrbitRequest(cmd.sequence, orbit_angle(cmd.action), log.radius))
        elif cmd.type in MANUAL_SKILLS and log.stage == "reposition" and not log.failed:
            output.set_value(OrbitRequest(cmd.sequence, log.square_offset, log.radius))
        else:
            output.set_value(OrbitRequest())

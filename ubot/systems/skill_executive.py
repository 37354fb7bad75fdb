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
skill (PUSH, LIFT, FLIP, a carry) asked for off square first orbits to the square view in front
of the face the ATG acts on: from a square view the face seen in front, from a corner view the
clockwise one of the two side faces seen (the diagonal node's front, as the ATG's model of those
actions has it, :mod:`ubot.belief.arcube`; which face from where the tags were seen,
:func:`~ubot.perception.faces.front_direction`, the angle from the camera's pose estimate,
:func:`square_offset`), takes the cube's range and bearing from the next frame, then acts.  A face parameter
(``FLIP+90``, :func:`~ubot.belief.arcube.split_action`, Sec. 5.2.1) turns that reposition on by
the ORBIT that brings the face in front (:func:`face_turn`), so the skill acts on that face.
A manual skill can turn its cube part way (a PUSH by 15-25 deg, where the thesis's robot saw
"approximately 45 deg ... revealing a three-feature visual aspect", Sec. 5.2.1): the camera then
sees the cube from between the ATG's canonical views, and the ORBITs after it land between nodes
too.  So after a manual skill the executive **aligns** the view onto the node of the aspect the
camera sees (Sec. 5.2.2: a node is an aspect, the tags visible): if the next frame puts the line
of sight more than :data:`ALIGN_TOL` off that node's view (square to a side face for two tags,
the corner between the two side faces seen for three: :func:`node_offset`), it orbits by the
residual and observes from there.  It also comes back to the observing distance
(:data:`VIEW_RADIUS`, within :data:`RANGE_TOL`): a PUSH leaves its cube 10-15 cm farther off, and
after three pushes from 1.0 m (1.14, 1.27, 1.47 m, traced) the camera saw no aspect.  The
align's time is part of the action's.
A skill that reports a failure, or one not in :data:`BUILT_SKILLS`, ends the episode with
``failed`` set, never with an invented outcome.

**Several objects** (Sec. 4.3.2, 5.3.3; ``hypotheses`` with more than one name): the robot starts
at a hub among the cubes and first **surveys** it, turning in place by :data:`SURVEY_STEP` for a
full turn; the detections of those frames, clustered by their world positions (single linkage
within :data:`HYPOTHESIS_GATE`, ``scipy.cluster.hierarchy``), are the spatial hypotheses h_k,
each with its first observation from the frame that saw it nearest the optical axis.  The
decision system then commands (hypothesis, action).  The ATG's aspect nodes are relative to the
robot's view, so a hypothesis's belief stays true only if the robot comes back to where it last
saw that cube from: the executive remembers, per hypothesis, the cube's position and the
direction it was last seen from, and a command on another hypothesis than the one the robot
stands at first **travels** there through the hub: ORBIT about the current cube to the hub's
side, drive to the hub, drive to the target's observing circle (:data:`VIEW_RADIUS`) on the hub's
side, and ORBIT about it to the remembered direction.  The robot knows where it is only by dead
reckoning (:class:`Odometry`: the estimator's wheel travel and heading, integrated), and where a
cube is only as the camera measured it from there (range and bearing from the camera, placed in
the odometry frame), so drift across travels is real; each sighting re-measures the cube from the
current odometry.  Each leg is planned from the odometry when it starts and closed on it.

Only the commanded hypothesis gets an observation (its update is Eq. 4.8-4.9).  This departs
from Sec. 5.3.3, where "the belief update uses these benefits" of seeing several cubes at once:
here another cube seen in the background is not seen from the view its belief is relative to, so
its detection is not an observation of its node.  A frame's detection belongs to a hypothesis when
it lies within :data:`HYPOTHESIS_GATE` of where that cube was last seen.  The travel's time is
part of the action's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from scipy.cluster.hierarchy import fclusterdata

from ..belief.arcube import FACE_TURNS, split_action
from ..perception.faces import corner_direction, front_direction, observed_faces
from .abp_decision import ActionCommand, SkillStatus as DoneStatus
from .carry_route import carry_waypoints
from .manipulation import CARRY_BACK, CARRY_SKILLS, MANUAL_SKILLS, STANDOFF, ManipulationRequest, ManipulationStatus
from .orbit import OrbitRequest, SkillStatus as OrbitStatus, orbit_phases
from .table_feasibility import infeasible_skills
from .table_reach import travel_to_table

__all__ = ["SkillExecutive", "ExecutiveLog", "Executed", "Target", "StructureLayout", "TemplatePart", "BUILT_SKILLS",
           "orbit_angle", "square_offset", "node_offset", "ALIGN_TOL",
           "Odometry", "in_odometry", "cluster_hypotheses", "SURVEY_STEP", "HYPOTHESIS_GATE", "VIEW_RADIUS"]

BUILT_SKILLS = ("ORBIT", "PUSH", "LIFT", "FLIP")


SQUARE_TOL = math.radians(4.0)  # a manual skill starts without repositioning when this square to a face
#: after a manual skill the robot observes from where it stands when this near an aspect node
#: (above the orbits' own error, 1-3 deg; below where a side face starts to show its tag)
ALIGN_TOL = math.radians(6.0)
RANGE_TOL = 0.06  # m: nor when this near the observing distance (VIEW_RADIUS)
#: the survey's turns: nine, 18 deg less than the camera's 58 deg field, so every bearing is seen
#: (and cubes spread at 120 deg are each seen on the optical axis)
SURVEY_STEP = math.radians(40.0)
#: m: detections this close are one hypothesis (the scene's cubes stand >= 2.1 m apart,
#: :data:`~ubot.diagrams.skills.MIN_CUBE_SEPARATION`, and a PUSH moves one by 10-15 cm)
HYPOTHESIS_GATE = 0.4
VIEW_RADIUS = 1.0  # m, axle to cube: the observing circle a travel ends on (the single-cube scenes' distance)
SKIP_ANGLE = math.radians(3.0)  # a travel leg's orbit smaller than this is not driven
SKIP_LINE = 0.05  # m, nor a drive shorter than this
TEMPLATE_GATE = 0.2  # m: the template's detections this close are one cube (its cubes stand >= 0.35 m apart)
SLOT_GATE = 0.15  # m: a template cube seen this near a template slot stands in it; a copy this near a staging slot


def _inside(area: tuple, p) -> bool:
    return area[0] <= p[0] <= area[1] and area[2] <= p[1] <= area[3]


@dataclass(frozen=True)
class StructureLayout:
    """What the robot knows of a structure copy's scene (Sec. 5.4.3: "both the original assembly and
    staging area ... are known to the robot"), in the odometry frame of its start: the template's
    and the staging area's rectangles (xmin, xmax, ymin, ymax), where the template's cubes stand
    (``template_slots``) and where each one's copy goes (``slots``, index for index), and the
    heading to put a copy down with (the copy's front then faces back along it, as the
    template's faces the robot's start)."""

    template_area: tuple
    staging_area: tuple
    template_slots: tuple
    slots: tuple
    place_heading: float

    def validate(self) -> None:
        for name in ("template_area", "staging_area"):
            a = getattr(self, name)
            if len(a) != 4 or not all(math.isfinite(v) for v in a) or a[0] >= a[1] or a[2] >= a[3]:
                raise ValueError(f"StructureLayout.{name} = {a!r} must be (xmin, xmax, ymin, ymax) finite, min < max")
        if not self.slots or len(self.slots) != len(self.template_slots):
            raise ValueError(f"StructureLayout: {len(self.template_slots)} template slots and {len(self.slots)} "
                             "staging slots: one staging slot per template slot, at least one")
        for name in ("template_slots", "slots"):
            if not all(len(v) == 2 and all(math.isfinite(x) for x in v) for v in getattr(self, name)):
                raise ValueError(f"StructureLayout.{name} = {getattr(self, name)!r} must be finite (x, y) [m]")
        if not math.isfinite(self.place_heading):
            raise ValueError(f"StructureLayout.place_heading = {self.place_heading} must be finite [rad]")


@dataclass(frozen=True)
class TemplatePart:
    """One cube of the template as the survey's camera saw it: which template slot, where, its aspect
    and which tag was in front and on top (:func:`~ubot.perception.faces.observed_faces`)."""

    slot: int
    position: tuple
    key: str | None
    faces: dict | None


def square_offset(R_WO: np.ndarray, to_camera: np.ndarray, diagonal: bool | None = None,
                  toward: np.ndarray | None = None) -> float:
    """The orbit angle [rad] (counter-clockwise positive) that turns the horizontal line of sight
    (cube to camera, ``to_camera``) onto a side-face normal of the cube at ``R_WO``: orbiting by it
    leaves the robot square in front of the face the ATG acts on (Sec. 5.2.2) without a face turn
    (``FLIP``; ``FLIP+90`` adds :func:`face_turn`).

    * ``diagonal`` True (the camera saw a corner, a ``3:`` aspect): the ATG's diagonal node (R,
      diagonal) is what an ORBIT+45 from (R, square) sees, and its manual actions act on R's front,
      the clockwise one of the two side faces seen: the normal at an angle in (-90, 0] deg.  (The
      nearer face is the wrong one when it lies counter-clockwise.  Seen in a structure copy: after
      three-tag views both cubes were carried with the face a quarter turn from the one the belief
      held in front, and both copies came out with that wrong front.)
    * ``diagonal`` False (a ``2:`` aspect, a square node): the nearest face.
    * None (no aspect): the nearest face, or from beyond 40 deg the clockwise one (a diagonal view).
    * ``toward`` (a horizontal direction, e.g. :func:`~ubot.perception.faces.front_direction` from
      the seen tags): the face whose normal is nearest it, whatever ``diagonal`` says.  From a view
      a few degrees off square that still shows three tags, the sign of Algorithm 1's yaw would
      decide between a -3 and a -89 deg reposition; which tag was seen where does not.

    The angle uses only which way the faces' normals point horizontally, which Algorithm 1's pose
    gets right even when its rotation puts two tags a quarter turn off."""
    v = np.asarray(to_camera, float)[:2]
    v = v / np.linalg.norm(v)
    angles = []
    for n in (R_WO[:, 0], -R_WO[:, 0], R_WO[:, 1], -R_WO[:, 1], R_WO[:, 2], -R_WO[:, 2]):
        h = n[:2]
        if np.linalg.norm(h) < 0.7:  # a face pointing up or down
            continue
        h = h / np.linalg.norm(h)
        angles.append(math.atan2(v[0] * h[1] - v[1] * h[0], float(v @ h)))
    if not angles:
        return 0.0
    best = min(angles, key=abs)
    if toward is not None:
        t = np.asarray(toward, float)[:2]
        to = math.atan2(v[0] * t[1] - v[1] * t[0], float(v @ t))
        return float(min(angles, key=lambda a: abs(math.remainder(a - to, 2 * math.pi))))
    if diagonal:  # the clockwise face of the corner seen
        return float(min((a for a in angles if -math.pi / 2 < a <= 1e-9), key=abs, default=best - math.pi / 2))
    if diagonal is None and best > math.radians(40.0):  # a diagonal view: onto the ATG's front (-45 deg)
        return float(best - math.pi / 2)
    return float(best)


def node_offset(R_WO: np.ndarray, to_camera: np.ndarray, diagonal: bool | None = None,
                corner: np.ndarray | None = None) -> float:
    """The orbit angle [rad] (counter-clockwise positive, as :func:`square_offset`) from the line of
    sight ``to_camera`` onto the canonical view of an ATG aspect node about the cube at ``R_WO``
    (Sec. 5.2.2): square to a side face, or at 45 deg from one, on a corner.  With phi the angle onto
    the nearest side-face normal (|phi| <= 45 deg):

    * ``diagonal`` False (two tags seen): phi;
    * ``diagonal`` True (three tags): onto ``corner`` (the horizontal direction from the cube to the
      corner seen, :func:`~ubot.perception.faces.corner_direction`) if given, else phi -+ 45 deg;
    * None (no aspect): the nearer of the two, phi if |phi| <= 22.5 deg, else phi -+ 45 deg."""
    phi = square_offset(R_WO, to_camera, diagonal=False)
    if diagonal and corner is not None:
        v, c = np.asarray(to_camera, float)[:2], np.asarray(corner, float)[:2]
        return float(math.atan2(v[0] * c[1] - v[1] * c[0], float(v @ c)))
    if diagonal or (diagonal is None and abs(phi) > math.pi / 8):
        return float(phi - math.copysign(math.pi / 4, phi))
    return float(phi)


def turn_angle(deg: float) -> float:
    """An orbit of ``deg`` degrees as the executive drives it: theta in [-pi, pi)."""
    theta = math.remainder(math.radians(deg), 2 * math.pi)
    return theta - 2 * math.pi if theta >= math.pi - 1e-9 else theta


def orbit_angle(action: str) -> float:
    """ORBIT+45k -> theta in [-pi, pi)."""
    return turn_angle(int(action.split("+")[1]))


def face_turn(action: str) -> float:
    """The orbit [rad] a manual action's face parameter adds to the reposition onto the front face:
    ``FLIP+90`` -> an ``ORBIT+90``'s angle, ``FLIP`` -> 0 (Sec. 5.2.1)."""
    return turn_angle(split_action(action)[1])


def face_action(skill: str, turn: int) -> str:
    """The ATG action of ``skill`` on the face turn ``turn`` brings in front: ``("FLIP", 90)`` -> ``FLIP+90``."""
    return skill if turn % 360 == 0 else f"{skill}+{turn}"


def _onto_front(o) -> float:
    """The reposition orbit [rad] from the camera's view of detection ``o`` onto the face its manual
    skills act on (:func:`square_offset`)."""
    d = o.X_WO.translation()[:2] - o.camera_position[:2]
    return square_offset(o.X_WO.rotation().matrix(), -d, diagonal=o.key.startswith("3:"), toward=front_direction(o))


def _pairs(vetoed: dict) -> tuple:
    """A veto dict as sorted ((hypothesis, action), why) pairs (immutable, for the history)."""
    return tuple(sorted(vetoed.items(), key=repr))


def _wrap(a: float) -> float:
    return float(math.remainder(a, 2 * math.pi))


@dataclass(frozen=True)
class Odometry:
    """The robot's planar pose by dead reckoning (Sec. 3.1.2.3): the estimator's wheel travel ``x``
    integrated along its heading ``psi`` (midpoint rule), from (0, 0) where it started."""

    xy: tuple = (0.0, 0.0)
    psi: float = 0.0
    travel: float = math.nan  # the estimator's x at the last step (nan: not started)

    def step(self, travel: float, psi: float) -> "Odometry":
        if math.isnan(self.travel):
            return Odometry(self.xy, float(psi), float(travel))
        d, mid = travel - self.travel, 0.5 * (self.psi + psi)
        return Odometry((self.xy[0] + d * math.cos(mid), self.xy[1] + d * math.sin(mid)), float(psi), float(travel))

    @property
    def position(self) -> np.ndarray:
        return np.array(self.xy, float)


def in_odometry(o, odom: Odometry, lead: float) -> np.ndarray | None:
    """Where the camera puts detection ``o`` (an ``ArcubeObservation``) in the odometry frame: its
    offset from the camera (range and bearing off the optical axis, and height), placed ahead of
    the odometry's axle by the camera's ``lead``; None if the frame has no finite offset."""
    p = o.X_WO.translation()
    d = p[:2] - o.camera_position[:2]
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(d)) and math.isfinite(o.camera_heading)):
        return None
    c, s = math.cos(-o.camera_heading), math.sin(-o.camera_heading)
    fwd, left = c * d[0] - s * d[1] + lead, s * d[0] + c * d[1]
    c, s = math.cos(odom.psi), math.sin(odom.psi)
    return np.array([odom.xy[0] + c * fwd - s * left, odom.xy[1] + s * fwd + c * left, float(p[2])])


def yaw_in_odometry(o, odom: Odometry) -> float:
    """The heading [rad, odometry frame] of the side-face normal of detection ``o``'s cube most
    nearly horizontal (its yaw, modulo a quarter turn): the camera's frame turned onto the odometry's."""
    R = o.X_WO.rotation().matrix()
    n = max((R[:, i] for i in range(3)), key=lambda v: float(np.hypot(v[0], v[1])))
    return float(math.atan2(n[1], n[0]) - o.camera_heading + odom.psi)


def cluster_hypotheses(positions: np.ndarray, gate: float = HYPOTHESIS_GATE) -> np.ndarray:
    """Spatial hypotheses (Sec. 4.3.2) of detections at ``positions`` (n x 2 or 3, world):
    single-linkage clusters within ``gate`` metres, labelled 0, 1, ... in order of first detection."""
    p = np.asarray(positions, float)
    if len(p) == 0:
        return np.zeros(0, int)
    if len(p) == 1:
        return np.zeros(1, int)
    raw = fclusterdata(p, t=gate, criterion="distance", method="single")
    order = {c: i for i, c in enumerate(dict.fromkeys(raw.tolist()))}
    return np.array([order[c] for c in raw.tolist()], int)


@dataclass
class Target:
    """What the robot remembers of a hypothesis: where its cube is (odometry frame, from the camera)
    and the direction it last saw it from (cube to axle, rad)."""

    position: np.ndarray
    view_angle: float
    #: where the survey first placed the cube: its table's centre (a PUSH moves the cube, not the table)
    table: np.ndarray | None = None
    table_yaw: float = 0.0  # rad, odometry frame: the table is square to the cube as first seen
    #: rad: the reposition orbit (:func:`square_offset`) from the view it was last located from onto
    #: the face its manual skills act on (the side they act from: :meth:`SkillExecutive.vetoes`)
    square_offset: float = 0.0


@dataclass(frozen=True)
class Executed:
    sequence: int
    action: str
    t_start: float  # when the command arrived (travel and repositioning are part of it)
    t_end: float  # when the skill ended
    key: str | None  # the camera's aspect after it
    hypothesis: object = 0
    #: ((hypothesis, action), why) pairs the tables ruled out for the next decision (:meth:`SkillExecutive.vetoes`)
    vetoed: tuple = ()
    aligned: float = 0.0  # rad, the orbit onto the seen aspect's node view before the observation (0: none)


@dataclass
class ExecutiveLog:
    executing: ActionCommand = field(default_factory=ActionCommand)
    finished: int = -1  # last sequence whose observation is published (-1: not even the first view, so the
    #: decision system, which waits for sequence 0, does not update on an empty observation)
    skill_end: float = math.nan  # when the executing skill reported done
    command_start: float = math.nan
    observation: dict = field(default_factory=dict)
    radius: float = 1.2
    bearing: float = 0.0  # rad, the located cube off the heading
    height: float = 0.25  # m, its centre above the floor
    failed: str = ""
    #: "survey"; then per command: "travel" (another hypothesis), "reposition" (a manual skill off
    #: square, an ORBIT), "await_view" (the next frame locates the cube), "act" (the skill itself),
    #: "align" (after a manual skill, onto the view of the aspect node seen)
    stage: str = ""
    after_view: str = ""  # the stage "await_view" goes on to
    view_after: float = math.nan  # a frame taken after this time locates the cube
    square_offset: float = 0.0  # rad, the orbit that would face the located cube's front (the ATG's) square-on
    node_offset: float = math.nan  # rad, the orbit onto the canonical view of the last frame's aspect (nan: not seen)
    aligned: float = 0.0  # rad, the align orbit driven after the executing skill (0: none)
    align_sent: bool = False  # the executing skill's align drive was sent (one per skill)
    reach: float = math.inf  # m, the manual skill's travel that keeps the wheels off the table (fixed at "act")
    orbit: OrbitRequest = field(default_factory=OrbitRequest)  # the last orbit / route request sent
    route: tuple = ()  # travel legs still to drive
    targets: dict = field(default_factory=dict)  # hypothesis -> Target
    focus: object = None  # the hypothesis whose observing circle the robot is on (None: the hub)
    hub: tuple = ()  # (x, y) the robot started from (odometry frame)
    odometry: Odometry = field(default_factory=Odometry)
    survey: list = field(default_factory=list)  # [(position, key, off-axis angle, faces, yaw)] of the survey's frames
    template: tuple = ()  # structure copy: the template's parts (TemplatePart) the survey saw
    #: structure copy, the carry under way: (place, via, place heading), the request's frame
    carry: tuple = ()
    #: {(hypothesis, action): why}: what the cubes' tables rule out from where the robot would act (per face: ``FLIP+90``)
    #: (:func:`~ubot.systems.table_feasibility.infeasible_skills`), published with ``skill_done``
    vetoed: dict = field(default_factory=dict)
    history: list = field(default_factory=list)  # [Executed]


class SkillExecutive(LeafSystem):
    def __init__(self, model, hypothesis=0, period: float = 0.05, radius: float = 1.2, camera_lead: float = 0.0,
                 hypotheses: tuple | None = None, layout: StructureLayout | None = None, table_size: float = 0.0,
                 front: tuple[float, float] = (0.0, 0.0)):
        """``camera_lead``: the camera's horizontal offset ahead of the wheel axle [m] in the posture
        the robot observes from (:func:`ubot.diagrams.skills.camera_lead`, from the kinematics).
        ``hypotheses``: the scene's object hypotheses (default ``(hypothesis,)``: one cube, no survey).
        ``layout``: a structure copy's scene (Sec. 5.4.3): the survey also perceives the template, and
        ``PICK-AND-PLACE+k`` carries a hypothesis's cube to staging slot k.  ``table_size`` [m]: the
        square table each cube was first seen on (0: none known), and ``front``: (ahead of the axle,
        either side of it) [m], the wheels' leading edge; a manual skill's forward drives stop
        short of the table (:func:`~ubot.systems.table_reach.travel_to_table`)."""
        super().__init__()
        if not (math.isfinite(table_size) and table_size >= 0 and len(front) == 2 and all(
                math.isfinite(v) and v >= 0 for v in front)):
            raise ValueError(f"SkillExecutive: table_size = {table_size}, front = {front!r} must be finite, >= 0 [m]")
        self._table_size, self._front = float(table_size), (float(front[0]), float(front[1]))
        if layout is not None:
            layout.validate()
            if hypotheses is None:
                raise ValueError("SkillExecutive: a structure copy (layout) needs the search scene's hypotheses")
        self._layout = layout
        self._lead = float(camera_lead)
        self._model = model
        self._hs = tuple(hypotheses) if hypotheses is not None else (hypothesis,)
        if len(set(self._hs)) != len(self._hs) or not self._hs:
            raise ValueError(f"SkillExecutive hypotheses = {self._hs!r} must be distinct and at least one")
        self._h = self._hs[0]
        self._action = self.DeclareAbstractInputPort("action", AbstractValue.Make(ActionCommand()))
        self._orbit = self.DeclareAbstractInputPort("orbit_status", AbstractValue.Make(OrbitStatus()))
        self._manip = self.DeclareAbstractInputPort("manipulation_status", AbstractValue.Make(ManipulationStatus()))
        self._obs = self.DeclareAbstractInputPort("observations", AbstractValue.Make([]))
        self._frame_time = self.DeclareVectorInputPort("frame_time", 1)
        #: the estimator's [x, theta, psi, xd, thetad, psid] (wheel odometry and the IMU): dead reckoning
        self._planar = self.DeclareVectorInputPort("planar_state", 6)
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
                                       lambda c, o: o.set_value(DoneStatus(self.log(c).finished,
                                                                           frozenset(self.log(c).vetoed))),
                                       prerequisites_of_calc=held)

    @property
    def hypotheses(self) -> tuple:
        return self._hs

    @property
    def multi(self) -> bool:
        return len(self._hs) > 1 or self._layout is not None

    @property
    def layout(self) -> StructureLayout | None:
        return self._layout

    def log(self, context) -> ExecutiveLog:
        return context.get_abstract_state(int(self._log)).get_value()

    @staticmethod
    def world_position(log: ExecutiveLog, p_odom, base_pose: tuple) -> np.ndarray:
        """A point of the odometry frame in the world, through the robot's true ``(xy, heading)``
        now (for logging the ground truth beside what the robot believes; never fed back)."""
        xy, heading = base_pose
        dpsi = heading - log.odometry.psi
        c, s = math.cos(dpsi), math.sin(dpsi)
        d = np.asarray(p_odom, float)[:2] - log.odometry.position
        return np.asarray(xy, float) + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])

    # -- perception ------------------------------------------------------------------------------
    def _locate(self, frames, log: ExecutiveLog, h, gate: float = HYPOTHESIS_GATE) -> tuple[int | None, str | None]:
        """The aspect of hypothesis ``h`` in this frame (its best-scoring detection; with several
        hypotheses only one within ``gate`` of where that cube was), and its range, bearing and height."""
        keys = [o for o in frames if o.key is not None]
        log.node_offset = math.nan
        target = log.targets.get(h)
        where = {id(o): in_odometry(o, log.odometry, self._lead) for o in keys}
        if self.multi and target is not None:
            keys = [o for o in keys if where[id(o)] is not None
                    and np.linalg.norm(where[id(o)][:2] - target.position[:2]) < gate]
        if not keys:
            return None, None
        o = max(keys, key=lambda o: o.score)
        d = o.X_WO.translation()[:2] - o.camera_position[:2]
        if np.all(np.isfinite(d)):
            log.radius = float(np.linalg.norm(d) + self._lead)
            if math.isfinite(o.camera_heading):
                log.bearing = float(math.remainder(math.atan2(d[1], d[0]) - o.camera_heading, 2 * math.pi))
            log.height = float(o.X_WO.translation()[2])
            log.square_offset = _onto_front(o)
            log.node_offset = node_offset(o.X_WO.rotation().matrix(), -d, diagonal=o.key.startswith("3:"),
                                          corner=corner_direction(o))
            if target is not None and where[id(o)] is not None:
                log.targets = {**log.targets, h: replace(target, position=where[id(o)], square_offset=log.square_offset)}
        try:
            return self._model.aspect_index(o.key), o.key
        except KeyError:  # an aspect no model of the set has: no observation
            return None, o.key

    def _record_survey(self, frames, log: ExecutiveLog) -> None:
        """Keep the frame's located detections (an aspect found: a stray partial view is no object)."""
        for o in frames:
            p = in_odometry(o, log.odometry, self._lead) if o.key is not None else None
            if p is not None:
                d = o.X_WO.translation()[:2] - o.camera_position[:2]
                off = abs(_wrap(math.atan2(d[1], d[0]) - o.camera_heading))
                faces = observed_faces(o) if self._layout is not None else None
                log.survey = [*log.survey, (p, o.key, off, faces, yaw_in_odometry(o, log.odometry), _onto_front(o))]

    def _end_survey(self, log: ExecutiveLog) -> None:
        """The survey's detections -> one Target and first observation per hypothesis (and, for a
        structure copy, the template's parts; detections in the staging area are no hypothesis)."""
        survey = list(log.survey)
        lay = self._layout
        if lay is not None:
            template = [m for m in survey if _inside(lay.template_area, m[0])]
            survey = [m for m in survey if not (_inside(lay.template_area, m[0]) or _inside(lay.staging_area, m[0]))]
            log.template = self._template_parts(template)
            if not log.template:
                log.failed = f"the survey saw no cube of the template ({len(template)} detections in its area)"
                return
        labels = cluster_hypotheses(np.array([m[0] for m in survey]).reshape(-1, 3))
        n = int(labels.max()) + 1 if len(labels) else 0
        if n != len(self._hs):
            log.failed = (f"the survey found {n} object hypotheses ({len(survey)} detections), the scene's task "
                          f"names {len(self._hs)}")
            return
        hub = np.array(log.hub)
        observation, targets = {}, {}
        for k, h in enumerate(self._hs):
            members = [survey[i] for i in np.flatnonzero(labels == k)]
            p, key, _, _, yaw, square = min(members, key=lambda m: m[2])  # the view nearest the optical axis
            targets[h] = Target(p, math.atan2(hub[1] - p[1], hub[0] - p[0]), np.array(p[:2], float), yaw, square)
            try:
                observation[h] = self._model.aspect_index(key) if key is not None else None
            except KeyError:
                observation[h] = None
        log.targets, log.observation, log.focus = targets, observation, None

    def _template_parts(self, detections: list) -> tuple:
        """The template's cubes: its detections clustered (:data:`TEMPLATE_GATE`), each cluster's
        view nearest the optical axis with faces read, given the template slot it stands nearest."""
        if not detections:
            return ()
        labels = cluster_hypotheses(np.array([m[0] for m in detections]).reshape(-1, 3), TEMPLATE_GATE)
        best: dict = {}  # slot -> (distance to it, part): one part per slot, the cluster nearest it
        for k in range(int(labels.max()) + 1):
            members = [detections[i] for i in np.flatnonzero(labels == k)]
            with_faces = [m for m in members if m[3] is not None] or members
            p, key, _, faces = min(with_faces, key=lambda m: m[2])[:4]
            near = [math.dist(p[:2], q) for q in self._layout.template_slots]
            slot = int(np.argmin(near))
            if near[slot] < SLOT_GATE and (slot not in best or near[slot] < best[slot][0]):
                best[slot] = (near[slot], TemplatePart(slot, tuple(float(v) for v in p), key, faces))
        return tuple(best[k][1] for k in sorted(best))

    # -- driving ---------------------------------------------------------------------------------
    def _send(self, log: ExecutiveLog, theta: float = 0.0, radius: float = 1.0, phases: tuple = ()) -> None:
        """Send the next orbit / route request; an orbit about a cube the robot places outside
        ORBIT's 0.3-3 m ends the episode with the reason (it would circle the wrong centre)."""
        if (theta or any(k == "arc" for k, _ in phases)) and not (math.isfinite(radius) and 0.3 <= radius <= 3.0):
            log.failed = f"ORBIT about a cube {radius:.2f} m away: outside 0.3-3 m (the cube's estimate is lost)"
            return
        log.orbit = OrbitRequest(log.orbit.id + 1, theta, float(radius), tuple(phases))

    def _orbit_done(self, context, log: ExecutiveLog) -> bool:
        st = self._orbit.Eval(context)
        if st.id == log.orbit.id and st.done:
            log.view_after = st.t_end
            return True
        return False

    def _travel_legs(self, h) -> tuple:
        return ("leave", "hub", "entry", "approach")

    def _next_leg(self, log: ExecutiveLog) -> bool:
        """Start the next travel leg that has anything to drive (planned from the odometry); False
        when none is left."""
        p, psi = log.odometry.position, log.odometry.psi
        h = log.executing.hypothesis
        hub, target = np.array(log.hub), log.targets[h]
        while log.route:
            leg, log.route = log.route[0], log.route[1:]
            if leg in ("leave", "approach"):
                if leg == "leave" and log.focus is None:  # at the hub already
                    continue
                if leg == "leave":  # to the hub's side of the cube it stands at
                    about = log.targets[log.focus].position[:2]
                    angle = math.atan2(hub[1] - about[1], hub[0] - about[0])
                else:  # to where it last saw the target from
                    about, angle = target.position[:2], target.view_angle
                rel = p - about
                theta = _wrap(angle - math.atan2(rel[1], rel[0]))
                if abs(theta) > SKIP_ANGLE:  # face the cube first: the orbit turns about what is ahead
                    face = _wrap(math.atan2(-rel[1], -rel[0]) - psi)
                    radius = float(np.linalg.norm(rel))
                    self._send(log, theta, radius, (("turn", face), *orbit_phases(theta, radius)))
                    return True
            else:
                c = target.position[:2]
                goal = hub if leg == "hub" else c + VIEW_RADIUS * (hub - c) / np.linalg.norm(hub - c)
                d = goal - p
                if np.linalg.norm(d) > SKIP_LINE:
                    heading = math.atan2(d[1], d[0])
                    phases = [("turn", _wrap(heading - psi)), ("line", float(np.linalg.norm(d)))]
                    if leg == "entry":  # face the cube from the circle
                        phases.append(("turn", _wrap(math.atan2(*(c - goal)[::-1]) - heading)))
                    self._send(log, phases=tuple(phases))
                    return True
        return False

    def _remembered(self, log: ExecutiveLog, h) -> None:
        p, psi = log.odometry.position, log.odometry.psi
        d = log.targets[h].position[:2] - p
        log.radius, log.bearing = float(np.linalg.norm(d)), _wrap(math.atan2(d[1], d[0]) - psi)
        log.height, log.square_offset = float(log.targets[h].position[2]), 0.0

    def _begin(self, log: ExecutiveLog) -> None:
        """The commanded skill itself, the robot in front of its cube."""
        cmd = log.executing
        if cmd.type in MANUAL_SKILLS + CARRY_SKILLS:  # Sec. 5.2.2's model: from a diagonal node, reposition first
            turn = _wrap(log.square_offset + (face_turn(cmd.action) if cmd.type in MANUAL_SKILLS else 0.0))
            if abs(turn) > SQUARE_TOL:
                log.stage, log.after_view = "reposition", "act"
                self._send(log, turn, log.radius)
            else:
                self._act(log)
        else:
            log.stage = "act"
            self._send(log, orbit_angle(cmd.action), log.radius)

    def _act(self, log: ExecutiveLog) -> None:
        """Stage "act"; a carry is planned now, from the odometry and the cube the camera located."""
        log.stage = "act"
        log.reach = self._reach(log, log.executing.hypothesis)
        if log.executing.type in CARRY_SKILLS:
            log.carry = ()
            try:
                log.carry = self._plan_carry(log)
            except ValueError as e:
                log.failed = f"{log.executing.action}: {e}"

    def _plan_carry(self, log: ExecutiveLog) -> tuple:
        """(place, via, place heading) of ``PICK-AND-PLACE+k`` in the request's frame (the robot
        now): staging slot k, the carry's waypoints round the cube's table from where the robot
        backs off to (:func:`~ubot.systems.carry_route.carry_waypoints`), the layout's heading."""
        lay, cmd = self._layout, log.executing
        k = int(cmd.action.split("+")[1]) if "+" in cmd.action else -1
        if lay is None or not 0 <= k < len(lay.slots):
            raise ValueError(f"no staging slot {k} (the layout has {len(lay.slots) if lay else 0})")
        p, psi = log.odometry.position, log.odometry.psi
        c = p + log.radius * np.array([math.cos(psi + log.bearing), math.sin(psi + log.bearing)])
        u = (c - p) / np.linalg.norm(c - p)
        back = STANDOFF[cmd.type] + CARRY_BACK
        slot, hw = np.asarray(lay.slots[k], float), lay.place_heading
        table = log.targets[cmd.hypothesis].table if cmd.hypothesis in log.targets else None
        via = carry_waypoints(c if table is None else table, c - back * u,
                              slot - back * np.array([math.cos(hw), math.sin(hw)]))
        cs, sn = math.cos(-psi), math.sin(-psi)

        def rel(v) -> tuple:
            d = np.asarray(v, float) - p
            return (float(cs * d[0] - sn * d[1]), float(sn * d[0] + cs * d[1]))

        return rel(slot), tuple(rel(v) for v in via), _wrap(hw - psi)

    def _update(self, context, state) -> None:
        log = replace(self.log(context))
        log.history = list(log.history)
        t = context.get_time()
        frames = self._obs.Eval(context)
        frame_time = float(self._frame_time.Eval(context)[0])  # -1 before the first frame
        cmd: ActionCommand = self._action.Eval(context)
        if log.failed:
            return
        s = self._planar.Eval(context)
        log.odometry = log.odometry.step(float(s[0]), float(s[2]))
        if log.finished < 0 and frame_time >= 0 and log.stage != "survey":  # the first view, before any action
            log.hub = tuple(log.odometry.xy)
            if self.multi:
                log.stage = "survey"
                self._record_survey(frames, log)
                self._send(log, phases=(("turn", SURVEY_STEP),))
            else:
                z, key = self._locate(frames, log, self._h)
                obs = [o for o in frames if o.key is not None]
                best = max(obs, key=lambda o: o.score) if obs else None
                p = in_odometry(best, log.odometry, self._lead) if obs else None
                if p is not None:
                    log.targets = {self._h: Target(p, math.atan2(-p[1], -p[0]), np.array(p[:2], float),
                                                   yaw_in_odometry(best, log.odometry), log.square_offset)}
                log.observation, log.finished, log.vetoed = {self._h: z}, 0, self.vetoes(log)
                log.history.append(Executed(0, "VIEW", t, t, key, self._h, _pairs(log.vetoed)))
        elif log.stage == "survey":
            if self._orbit_done(context, log) and frame_time > log.view_after:
                self._record_survey(frames, log)
                turns = round(2 * math.pi / SURVEY_STEP)
                if log.orbit.id < turns:  # the survey's turns are the executive's first requests
                    self._send(log, phases=(("turn", SURVEY_STEP),))
                else:
                    self._end_survey(log)
                    if not log.failed:
                        log.stage, log.finished, log.vetoed = "", 0, self.vetoes(log)
                        log.history.append(Executed(0, "SURVEY", 0.0, t, None, self._hs, _pairs(log.vetoed)))
        elif cmd.sequence > log.executing.sequence and cmd.type not in ("NONE", "DONE") and log.finished >= 0:
            log.executing, log.skill_end, log.command_start = cmd, math.nan, t
            log.aligned, log.align_sent = 0.0, False
            if cmd.type not in BUILT_SKILLS and not (self._layout is not None and cmd.type in CARRY_SKILLS):
                log.failed = f"skill {cmd.type} is not built in the physical world"
            elif cmd.hypothesis not in self._hs:
                log.failed = f"hypothesis {cmd.hypothesis!r} is not one of the scene's {self._hs}"
            elif self.multi and cmd.hypothesis != log.focus:
                log.stage, log.route = "travel", self._travel_legs(cmd.hypothesis)
                if not self._next_leg(log):
                    log.stage, log.after_view, log.view_after = "await_view", "begin", t
            else:
                self._begin(log)
        if log.failed:
            pass
        elif log.stage == "travel":
            if self._orbit_done(context, log) and not self._next_leg(log):
                log.stage, log.after_view = "await_view", "begin"
        elif log.stage == "reposition":
            if self._orbit_done(context, log):
                log.stage = "await_view"
        elif log.stage == "align":
            if self._orbit_done(context, log):  # the skill's observation is taken from here
                log.stage, log.skill_end = "act", log.view_after
        elif log.stage == "await_view" and frame_time > log.view_after:
            h = log.executing.hypothesis
            z, key = self._locate(frames, log, h)  # the cube's range and bearing from in front of it
            if key is None and self.multi and h in log.targets:  # not seen: where the robot remembers it
                self._remembered(log, h)
            if log.after_view == "begin":
                self._begin(log)
            else:
                self._act(log)
        elif log.stage == "act" and log.executing.sequence > log.finished:
            manual = log.executing.type in MANUAL_SKILLS + CARRY_SKILLS
            st = self._manip.Eval(context) if manual else self._orbit.Eval(context)
            sid = log.executing.sequence if manual else log.orbit.id
            if st.id == sid and st.done and math.isnan(log.skill_end):
                log.skill_end = st.t_end
                if st.failure:
                    log.failed = f"{log.executing.action} failed: {st.failure}"
            if not math.isnan(log.skill_end) and frame_time > log.skill_end and not log.failed:
                h = log.executing.hypothesis
                carried = log.executing.type in CARRY_SKILLS
                if carried and h in log.targets:  # the robot believes the cube is where it put it
                    slot = self._layout.slots[int(log.executing.action.split("+")[1])]
                    log.targets = {**log.targets, h: replace(log.targets[h], position=np.array(
                        [*slot, log.targets[h].position[2]]))}
                # a copy is looked for only in its own slot: the staging slots are nearer than the gate
                z, key = self._locate(frames, log, h, SLOT_GATE if carried else HYPOTHESIS_GATE)
                if log.executing.type in MANUAL_SKILLS and not log.align_sent and key is not None:
                    phases = self._align_phases(log)
                    if phases:
                        log.stage, log.align_sent = "align", True
                        self._send(log, log.aligned, VIEW_RADIUS, phases)
                        state.get_mutable_abstract_state(int(self._log)).set_value(log)
                        return
                log.observation = {h: z}
                # after a carry the robot stands at the staging area, at no search cube: a travel goes
                # straight to the hub
                log.finished, log.stage, log.focus = log.executing.sequence, "", (None if carried else h)
                if h in log.targets:  # where the robot saw it from: a later travel comes back here
                    p, c = log.odometry.position, log.targets[h].position
                    log.targets = {**log.targets, h: replace(log.targets[h],
                                                             view_angle=math.atan2(p[1] - c[1], p[0] - c[0]))}
                log.vetoed = self.vetoes(log)
                log.history.append(Executed(log.executing.sequence, log.executing.action, log.command_start,
                                            log.skill_end, key, h, _pairs(log.vetoed), log.aligned))
        state.get_mutable_abstract_state(int(self._log)).set_value(log)

    def _align_phases(self, log: ExecutiveLog) -> tuple:
        """The drive that aligns the view after a manual skill, from the cube the camera just located:
        face it, drive to :data:`VIEW_RADIUS` from it, orbit onto its aspect's node view
        (:func:`node_offset`); () when already within :data:`RANGE_TOL` and :data:`ALIGN_TOL`.  Sets
        ``log.aligned`` (the orbit's angle)."""
        theta = log.node_offset if math.isfinite(log.node_offset) and abs(log.node_offset) > ALIGN_TOL else 0.0
        line = log.radius - VIEW_RADIUS
        if not theta and abs(line) <= RANGE_TOL:
            return ()
        log.aligned = theta
        phases = [("turn", log.bearing)] if abs(log.bearing) > SKIP_ANGLE else []
        if abs(line) > RANGE_TOL:
            phases.append(("line", line))
        return (*phases, *orbit_phases(theta, VIEW_RADIUS))

    def _manip_request(self, context, output) -> None:
        log = self.log(context)
        cmd = log.executing
        if cmd.type in MANUAL_SKILLS and log.stage == "act" and not log.failed:
            output.set_value(ManipulationRequest(cmd.sequence, cmd.type, log.radius, log.bearing, log.height,
                                                 reach=log.reach))
        elif cmd.type in CARRY_SKILLS and log.stage == "act" and log.carry and not log.failed:
            place, via, heading = log.carry
            output.set_value(ManipulationRequest(cmd.sequence, cmd.type, log.radius, log.bearing, log.height,
                                                 place=place, via=via, place_heading=heading))
        else:
            output.set_value(ManipulationRequest())

    def _reach(self, log: ExecutiveLog, h) -> float:
        """The travel toward hypothesis ``h``'s cube that keeps the wheels off its table (inf: no table
        known, or none given, ``table_size`` 0)."""
        target = log.targets.get(h)
        if target is None or target.table is None or self._table_size <= 0:
            return math.inf
        return travel_to_table(log.odometry.xy, log.odometry.psi + log.bearing, target.table, target.table_yaw,
                               self._table_size, *self._front)

    def vetoes(self, log: ExecutiveLog) -> dict:
        """``{(hypothesis, action): why}``: the manual actions each remembered cube's table rules out
        (:func:`~ubot.systems.table_feasibility.infeasible_skills`), acting from the side the robot
        would act from: where it last saw the cube from (a travel comes back there), turned by the
        reposition onto its ATG front measured then (the robot's own knowledge: camera and odometry)
        and by the action's face turn (``FLIP+90``: from the side an ORBIT+90 brings it to)."""
        if self._table_size <= 0:
            return {}
        out = {}
        for h, target in log.targets.items():
            if target.table is None:
                continue
            for turn in FACE_TURNS:
                a = target.view_angle + target.square_offset + turn_angle(turn)
                why = infeasible_skills(target.position[:2], (math.cos(a), math.sin(a)), target.table,
                                        target.table_yaw, self._table_size, *self._front)
                out.update({(h, face_action(skill, turn)): reason for skill, reason in why.items()})
        return out

    def _request(self, context, output) -> None:
        log = self.log(context)
        output.set_value(log.orbit if not log.failed else OrbitRequest())

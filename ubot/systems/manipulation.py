"""PUSH, LIFT and FLIP (Sec. 5.2.1) on a balancing uBot: a phase sequencer over the balancer's
``[v, omega]`` command and the arms' implicit PD targets.

Each action is parameterised in the object frame as the ATG stores it (Sec. 4.2.3.2:
:func:`ubot.belief.arcube._params`: the face to push, the two grasp points) and mapped into the
robot's frame through the cube's estimated pose: its range, bearing and height from the camera
(:class:`ManipulationRequest`).  The plan (:func:`manipulation_plan`) is

* **PUSH**: face the cube, drive to :data:`STANDOFF` ["PUSH"], reach the right hand (by a point
  beside the face) to :data:`PUSH_GAP` before the front face's centre, :data:`PUSH_HEIGHT` above
  the cube's base, and drive on by the gap plus :data:`PUSH_DISTANCE`: the held arm pushes along
  the face normal.  The base pushes, not the arm: a balancing robot is compliant fore and aft
  (Sec. 3.1: "low input impedance longitudinally"), so an arm pushing on its own drives the robot
  back rather than the cube forward.  Then withdraw, arm home, back off to the start;
* **LIFT / FLIP**: face, approach, open both hands beside the grasp points, close them to
  :data:`SQUEEZE` inside the cube's sides (the PD's error is the grip force), raise by
  :data:`RAISE`, drive the grip line back over the centre the cube was grasped at ("put back": a
  FLIP's cube swings under a grip near its front face, half an edge nearer the robot, and the
  raise leans the robot; only a cube that hangs still, :data:`UNSETTLED_SKIP`), lower until the
  wrists feel the table take the load, open, arms home, back off.  A grasp that holds nothing
  after the raise opens where it is (:data:`SLIPPED_SKIP`).
  LIFT grasps above the geometric centre (:data:`LIFT_GRIP`), FLIP near the front face (Sec. 5.2.1).
  Before closing, the "align" drive servos the open hands onto the grasp points along the
  heading (:data:`ALIGN_TOL`);
* **PICK-AND-PLACE** (the structure copy's skill, Sec. 5.4.3): grasp and raise as LIFT, then carry
  the cube while balancing and driving (back by :data:`CARRY_BACK`, turn, drive across, turn back,
  drive in) until it hangs above the target (``ManipulationRequest.place``, the robot's frame),
  lower, release, home, and back off to the observing range in front of where it was put.

Every arm target comes from :func:`ubot.plant.reach.arm_reach` (Drake IK, the balancing pitch
iterated).  A phase ends when its controller has converged, never on a timer: a drive when the
odometry says the distance is covered and the robot is still,
an arm move when its interpolated target has arrived and the arm joints have stopped (closing on
the cube they stall against it).  The skill fails, with the reason, when an arm cannot reach
(``arm blocked``: stopped far from a free-space target), when the grasp holds nothing after the
raise of a PICK-AND-PLACE (``cube dropped``; a LIFT or FLIP that holds nothing lets go and reports
``slipped``: the cube's new pose is an outcome) or when it runs past :data:`PHASE_TIMEOUT` in one phase (``stalled``).
Nothing here reads the cube's true pose: the wrists' force sensors are the robot's only touch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from ..belief.arcube import MANUAL_SKILLS  # the ARcube ATG's manual skills, defined once there
from ..plant.postures import balance_pitch
from ..plant.reach import ReachError, arm_joints, arm_press, arm_reach
from ..plant.specs import SIDES
from .orbit import line_command, turn_command

__all__ = ["MANUAL_SKILLS", "CARRY_SKILLS", "SKILLS", "ManipulationRequest", "ManipulationStatus", "Phase", "manipulation_plan",
           "ManipulationSkill", "windowed_load", "holds", "told_mass", "STANDOFF", "PUSH_DISTANCE", "PUSH_HEIGHT", "SQUEEZE", "RAISE"]

CARRY_SKILLS = ("PICK-AND-PLACE",)  # not an ARcube ATG action: the structure copy's (Sec. 5.4.3)
SKILLS = MANUAL_SKILLS + CARRY_SKILLS
#: cube centre ahead of the axle while acting [m]: the grasp points within reach (Sec. 5.2.1)
#: PUSH stands farther off, its hand within the arm's reach (from 0.58 m it is not): a
#: push drives the robot on by 10-15 cm, and from 0.46 m the wheels (0.115 m radius) met the edge
#: of a 0.45 m table whose cube had been pushed to its far half (Table 5.2 episodes, trials 7 and
#: 8): propped on the table by its wheels and its hand, the robot could neither push nor back off
STANDOFF = {"PUSH": 0.52, "LIFT": 0.44, "FLIP": 0.48, "PICK-AND-PLACE": 0.44}
PUSH_GAP = 0.03  # m, hand surface to the face before the push
PUSH_HEIGHT = 0.08  # m above the cube's base: low, so the cube slides rather than tips (it tips above edge / 2 mu),
#: and clear of the table top by the hand's radius and 3.5 cm of arm sag
#: m driven on once the hand touches the face.  The balancer pushes with the lead of its reference
#: over the robot (:data:`~ubot.diagrams.skills.MOVING_LAG`), so when the cube breaks loose the
#: robot catches up and the cube slides 5-9 cm further: 10-15 cm in all
PUSH_DISTANCE = 0.05
PUSH_SPEED = 0.08  # m/s
PUSH_PRESS = 0.03  # m, the hand's PD target beyond the face and above the contact while pushing
APPROACH_SPEED = 0.25  # m/s
OPEN = 0.05  # m, hand surface clear of a side face before closing
SQUEEZE = 0.04  # m, the grip presses each hand this far into its side face: the PD's error is the grip
#: how far the grip rises [m].  FLIP: the cube first pivots on its far bottom edge, the table
#: carrying it; the grip line must rise to sqrt(1.5^2 + 1) / 2 = 0.90 edge above the table (0.08 m
#: above its start) before the cube passes 56 deg and swings under the grip (Sec. 5.2.1: the
#: front face to the top), with a margin for the arms' sag under the load.  LIFT: high enough for
#: a top-heavy cube's corners (0.80 edge from the grip line) to clear the table as it turns over.
RAISE = {"FLIP": 0.10, "LIFT": 0.12, "PICK-AND-PLACE": 0.12}
#: LIFT's grip line above the cube's centre, in half-edges (Sec. 5.2.1: "above the geometric
#: center"): a uniform cube hangs below it, while the centre of mass of a cube with its insert at
#: the top face (0.45 half-edge up, :class:`~ubot.perception.arcube_body.CubeMass`) is above it, so
#: that cube turns over.  At 0.5 the insert's centre of mass is 5 mm below the line; with point
#: contacts that cube then made a quarter turn (3/3).  With the hydroelastic grip 0.5 turns it over
#: as well in the test scene (checked once); 0.25 is what the committed learned rows and the
#: session-9 bench were measured with.
LIFT_GRIP = 0.25
#: PICK-AND-PLACE's grip line [half-edges above the centre]: higher than LIFT's, so that the cube
#: keeps its orientation while it is carried (a structure copy places it as it was oriented)
PLACE_GRIP = 0.5
CLEAR = 0.12  # m behind where the hands closed on the cube: backed to with the hands open before they go home
CARRY_BACK = 0.30  # m backed off with the cube before driving across: the wheels and the held cube clear the table
CARRY_SPEED = 0.15  # m/s with the cube in the hands
#: phases in which the wrists carry the cube: the balancer is told its weight (Sec. 3.4)
CARRYING = ("raise", "settle", "put back", "resettle", "carry back", "carry turn", "carry", "carry face", "carry in", "steady", "lower")
ARM_SPEED = 0.8  # rad/s, the fastest joint's interpolation speed
LIFT_SPEED = 0.25  # rad/s while the cube is in the hands: slow enough that it turns about the grip quasi-statically
ARM_STOPPED = 0.04  # rad/s, every arm joint slower than this: the move has ended
ARM_ARRIVED = 0.08  # rad, a free-space move that stops farther than this is blocked
#: s: an arm move against the cube (guarded) whose target has arrived but whose joints still creep (a
#: cube balanced on its edge in the grip, the base turning under it) has done what it can: go on
CREEP_MAX = 3.0
#: A LIFT or FLIP whose raised grasp holds less than :data:`DROPPED` (the cube slipped out, or leans
#: half turned on the table's edge, pivoting in the grip) skips these phases and instead opens the
#: hands where they are ("let go"): the cube falls as its weight takes it.  Lowering hands that
#: squeeze a leaning cube pressed it back down and pushed the robot back: measured on a top-insert
#: FLIP (``o_1``) lodged at 43 deg, the base rolled back 15 cm during the lower and the cube
#: ended 13 cm nearer the robot, and a second FLIP took it off its table.
SLIPPED_SKIP = ("put back", "resettle", "lower")
#: A cube still swinging or rocking when "settle" gives up (:data:`SETTLE_MAX`: an eccentric cube
#: tumbling about the grip line, or one lodged half turned on the table's edge) is not put back:
#: the drive chased the swing.  Measured on a top-insert FLIP (``o_5``, learn-transitions seed 7002):
#: the base rocked +-13 cm and the cube ended 17.7 cm from where it stood (6.8 cm without it).
UNSETTLED_SKIP = ("put back", "resettle")
UNLOAD = 0.35  # lowering ends when the wrists carry less than this fraction of the lifted load
DROPPED = 2.0  # N, a raised grasp carrying less than this holds nothing
PHASE_TIMEOUT = 20.0  # s
#: The "push" drive is guarded: it ends once the odometry has not passed its farthest advance by
#: BLOCKED_MOVE for BLOCKED_TIME (the cube will not go, or the wheels met the table): the push did what
#: it could, and the cube's pose is its outcome (``ManipulationStatus.blocked``).  The time lets the
#: balancer's reference run MOVING_LAG (0.4 m) ahead at PUSH_SPEED: its full push.
BLOCKED_MOVE = 0.01  # m
BLOCKED_TIME = 5.0  # s
SETTLED = 1.0  # N: the held cube has stopped swinging when the wrists' force stays within this ...
SETTLE_TIME = 0.5  # s ... for this long
SETTLE_MAX = 4.0  # s: a cube still rocking after this is put down as it is (not a failure: it is held)
#: Anti-sway while settling: the grip's torsional friction (the hands' hydroelastic patches) damps a
#: cube that has turned over on the grip line; what swing is left, like a crane's trolley the hands
#: then move with ``d pivot/dt = -SWAY_GAIN F_x - pivot / SWAY_LEAK`` (``F_x`` the wrists' summed
#: force along the heading: the cube's pull, in phase with its swing), which draws the swing's energy
#: out through the pivot, bounded by ``SWAY_MAX``.
SWAY_GAIN = 0.012  # m/s per N
SWAY_LEAK = 1.5  # s
SWAY_MAX = 0.05  # m
#: m: the "align" drive ends when the hands' centres are this close to their grasp point along the
#: heading.  With the hands open beside the cube, the robot compares where its own kinematics put
#: them (joint encoders, the IMU's pitch) with where the cube is (the request's range less the
#: odometry's travel since) and drives the difference out, servoing on both as they change.  The
#: arm targets are solved at the balancing pitch the planner predicts; the robot balances at
#: another and creeps as the arms swing out.  Measured on a 1 kg LIFT without it: the robot rolled
#: 2.3 cm on while the hands opened, which left them 1.7 cm ahead of the cube's centre (the robot's
#: belief of the miss within 2 mm of the truth), and a cube gripped 5 cm above its centre hung
#: 22 deg from upright and swung +-11 deg.
ALIGN_TOL = 0.003
ALIGN_TIME = 3.0  # s: a balancing base that has not servoed the hands home by then goes on as it is
#: The base holds its place on the odometry while the hands grip, raise, settle and lower the cube
#: (where the hands closed on it, or where a put-back drive left it; ``v = HOLD_GAIN (x_hold - x)``,
#: within ``HOLD_SPEED``, outside ``HOLD_DEADBAND``).  Without it,
#: measured on a top-heavy FLIP whose cube lodged half-turned (110 deg) on the table's edge: the
#: balancer's position loop alone let the base roll back 18 cm during the raise, and it dragged
#: the cube off the table.  With the hold (bench skills' seeds, camera on): top-insert FLIP 2/3
#: done (was 1/3), edge insert 2/3 (unchanged: one fall), uniform FLIP and every LIFT 3/3.  A
#: stiffer hold (2 1/s, 0.1 m/s) rocked the base +-15 cm with the swinging cube; a higher FLIP
#: raise (0.14 m) let the cube swing free and felled the robot.
HOLD_GUARDS = ("grip", "settle", "unload")
HOLD_GAIN = 0.8  # 1/s
HOLD_SPEED = 0.06  # m/s
HOLD_DEADBAND = 0.005  # m
#: s: the ``payload`` mass the balancer is told (Sec. 3.4) while the wrists carry the cube
#: (:data:`CARRYING`) is the mean of the load felt over this window (:func:`windowed_load`; but
#: see :data:`KNOWN_LOAD`).
#: A cube turning over in the grip loads the wrists from 0 to twice its weight within 0.2 s;
#: told that raw, the COM compensator threw the pitch set-point between -8.5 and -14 deg and the
#: robot fell (``manual_trial`` FLIP / edge, seed 8002, ``o_0``; session 15).  Averaged over
#: 0.4 s that FLIP ends done with a 5.7 deg worst pitch error.  A box, not the 0.5 s low-pass
#: session 15 tried: a load that comes on is told in full after one window (the low-pass still
#: missed 45% of it then, and the base rolled on under the unannounced cube).  A slower swing
#: (a top-insert cube's, about 1 Hz) is not averaged out; the 27 re-learning trials' worst pitch
#: error was 5.7 deg (7.9 told raw).
PAYLOAD_WINDOW = 0.4
#: phases after the settle whose payload is the weight the settle measured (``st.load``), not the
#: window: the cube's mass does not change while it is put back, and a 1 Hz swing told through the
#: window moved the set-point with it, the base rocked with the swing, and the rocking grew (Table
#: 5.2, hand-built trial 0, ``o_1``'s third FLIP: the window told 0.02-0.96 kg of a 0.9 kg cube, the
#: resettle's base swung over 22 cm and its wheels ran into the table).  "lower" still feels the
#: table take the load.
KNOWN_LOAD = ("put back", "resettle")
#: phases of a PICK-AND-PLACE carrying its cube across: a grasp that holds nothing over the window
#: (:func:`holds`) in any of them ends the skill, "cube dropped while carried"
CARRIED = ("carry back", "carry turn", "carry", "carry face", "carry in", "steady")
GRAVITY = 9.81


@dataclass(frozen=True)
class ManipulationRequest:
    """Act ``skill`` on the cube at ``range`` metres (axle to centre, horizontal) and ``bearing``
    radians off the heading, its centre ``height`` metres above the floor, edge ``edge``; ``id`` > 0
    starts a new skill."""

    id: int = 0
    skill: str = "NONE"
    range: float = 1.2
    bearing: float = 0.0
    height: float = 0.1
    edge: float = 0.2
    place: tuple = ()  # PICK-AND-PLACE: (x, y) [m] of the cube centre's target, the robot's frame at the request
    #: PICK-AND-PLACE: axle waypoints (x, y) [m, the request's frame] driven through after backing off
    #: with the cube (around its own table, :func:`~ubot.systems.carry_route.carry_waypoints`)
    via: tuple = ()
    #: PICK-AND-PLACE: the heading [rad, the request's frame] to put the cube down with; nan keeps the
    #: heading the robot grasped it with.  The cube turns with the robot, so its front faces the robot.
    place_heading: float = math.nan
    #: m: the odometry travel along the heading (after the "face" turn) that keeps the wheels off the
    #: cube's table (:func:`~ubot.systems.table_reach.travel_to_table`); a PUSH's drives and a LIFT's or
    #: FLIP's put-back stop there (their approach, which stands still against the cube, is not cut)
    reach: float = math.inf


@dataclass(frozen=True)
class Phase:
    name: str
    kind: str  # "turn" (amount: rad), "drive" (amount: m along the heading from where the skill started,
    # so a drift while the arms worked is driven out), "arms" (targets: joint -> rad), "align" (amount: m,
    # where the hands' centres should be ahead of the cube's: a drive that servos them there, :data:`ALIGN_TOL`)
    amount: float = 0.0
    speed: float = APPROACH_SPEED
    targets: tuple = ()  # ((joint, angle), ...)
    guard: str = ""  # "grip"/"push": may stop short against the cube (a drive: when blocked, :data:`BLOCKED_TIME`);
    # "unload": ends when the table takes the load
    arm_speed: float = 0.0  # rad/s, the fastest joint's interpolation speed (0: :data:`ARM_SPEED`)
    pitch: float = math.nan  # rad, the balancing pitch the targets were solved at (arms phases)
    sway: tuple = ()  # ((joint, d angle / d x), ...): moving both hands forward (the anti-sway of "settle")
    #: m: the farthest odometry travel (since the skill began) an "align" may servo to: the put-back's
    #: stops short of the cube's table (``ManipulationRequest.reach``)
    limit: float = math.inf
    #: an "align" whose goal is sensed once, as it starts (``ManipulationStatus.align_goal``), not re-sensed
    #: every tick: the put-back's, whose cube hangs still then and swings once the drive moves it
    goal_once: bool = False


@dataclass
class ManipulationStatus:
    id: int = 0
    skill: str = "NONE"
    phase: int = -1
    done: bool = False
    failure: str = ""
    t_start: float = math.nan
    t_end: float = math.nan
    phase_times: list = field(default_factory=list)  # (phase name, end time)
    phase_t0: float = 0.0
    psi0: float = 0.0
    x0: float = 0.0
    x_start: float = 0.0  # odometry travel when the skill started
    x_hold: float = math.nan  # odometry travel the base holds while the hands grip (nan: no hold)
    moved_x: float = 0.0  # a guarded drive's farthest odometry travel (advanced by BLOCKED_MOVE) ...
    moved_t: float = 0.0  # ... and when
    #: what cut the push short: the guarded drive that stopped advancing (BLOCKED_TIME), or "table"
    #: when the table left the wheels less than the push's travel (``ManipulationRequest.reach``)
    blocked: str = ""
    q_from: tuple = ()  # the arm targets at the phase start
    pitch_from: float = math.nan  # the pitch those targets were solved at
    load0: float = 0.0  # wrists' vertical force with free hands
    load: float = 0.0  # the load carried at the end of the raise
    felt: tuple = ()  # the masses felt at the wrists over the last PAYLOAD_WINDOW while carrying, newest last
    settle_force: tuple = ()  # the wrists' summed force when it last changed by more than SETTLED
    settle_t: float = 0.0
    pivot: float = 0.0  # m, the hands' anti-sway shift along the heading
    slipped: bool = False  # the grasp held less than DROPPED after the raise: released where the cube lay
    settled: bool = False  # "settle" ended with the held cube still (not by SETTLE_MAX)
    cube_range: float = math.nan  # m, the request's range: the cube's centre ahead of the axle at the start
    align_miss: float = math.nan  # m, how far the hands missed their grasp point when the "align" drive began
    align_left: float = math.nan  # m, ... and when it ended (within ALIGN_TOL, or as ALIGN_TIME left it)
    #: m: a :attr:`Phase.goal_once` align's odometry goal, sensed as it began and limited by the table
    #: (:attr:`Phase.limit`); nan: not begun (one such phase per plan, the put-back)
    align_goal: float = math.nan

    def __deepcopy__(self, memo):
        """Drake copies abstract state every 10 ms: every field is immutable except the list,
        so a shallow copy with its own list is a deep one (at a fifth of ``copy.deepcopy``'s cost)."""
        return replace(self, phase_times=list(self.phase_times))

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


def manipulation_plan(model, home: dict[str, float], req: ManipulationRequest) -> list[Phase]:
    """The phases of ``req`` for a robot whose arms rest at ``home`` (see the module docstring).

    Raises :class:`~ubot.plant.reach.ReachError` if a grasp or push point is out of reach."""
    if req.skill not in SKILLS:
        raise ValueError(f"manipulation_plan: skill {req.skill!r} is not one of {SKILLS}")
    if req.skill in CARRY_SKILLS and (len(req.place) != 2 or not np.all(np.isfinite(req.place))):
        raise ValueError(f"manipulation_plan: {req.skill} needs place = (x, y) finite [m], got {req.place!r}")
    if req.skill in CARRY_SKILLS and not all(len(v) == 2 and np.all(np.isfinite(v)) for v in req.via):
        raise ValueError(f"manipulation_plan: {req.skill}'s via waypoints must be (x, y) finite [m], got {req.via!r}")
    if req.skill in CARRY_SKILLS and math.isinf(req.place_heading):
        raise ValueError(f"manipulation_plan: {req.skill}'s place_heading = {req.place_heading} (nan keeps the heading)")
    if not req.reach >= 0.0:
        raise ValueError(f"manipulation_plan: reach = {req.reach} m must be >= 0 (inf: no table in the way)")
    s, rh = req.edge / 2, model.layout.hand_radius
    xc, zc = STANDOFF[req.skill], req.height
    if req.skill == "PUSH":  # pushing drives on into the table: stand off farther if the table is in the
        xc = max(xc, req.range - req.reach)  # way, the arm reaching out (ReachError beyond it)
    approach = req.range - xc
    def arms(name: str, q: dict, guard: str = "", speed: float = 0.0) -> Phase:
        return Phase(name, "arms", targets=tuple(sorted(q.items())), guard=guard, arm_speed=speed,
                     pitch=balance_pitch(model, q, level_head=False))

    phases = []
    turned = req.bearing if abs(req.bearing) > math.radians(1.0) else 0.0  # the "face" turn, if any
    if turned:
        phases.append(Phase("face", "turn", turned))
    phases.append(Phase("approach", "drive", approach))
    if req.skill == "PUSH":
        hand = np.array([xc - s - rh - PUSH_GAP, 0.0, zc - s + PUSH_HEIGHT])
        clear = arm_reach(model, home, {"right": hand + [-0.08, -0.15, 0.0]})  # beside and before the face
        reach = arm_reach(model, clear, {"right": hand})
        # once touching, the PD presses the hand forward and *up* on the face: the friction it raises
        # lifts the cube a little instead of pressing it into the table as a sagging arm would
        press = arm_press(model, reach, {"right": [PUSH_GAP + PUSH_PRESS, 0.0, PUSH_PRESS]})
        phases += [arms("clear", clear), arms("reach", reach), arms("press", press, "push"),
                   Phase("push", "drive", min(approach + PUSH_GAP + PUSH_DISTANCE, req.reach), PUSH_SPEED,
                         guard="push"),
                   arms("relax", reach, "push"), Phase("withdraw", "drive", approach, PUSH_SPEED), arms("back", clear),
                   arms("home", home), Phase("back off", "drive", 0.0)]
        return phases
    # FLIP: near the front face; LIFT and PICK-AND-PLACE: above the centre, so a uniform cube hangs
    # below the grip line (through the centre it would turn with the first touch of the table and stay turned)
    grips = {"FLIP": (xc - s / 2, zc), "LIFT": (xc, zc + LIFT_GRIP * s), "PICK-AND-PLACE": (xc, zc + PLACE_GRIP * s)}
    gx, gz = grips[req.skill]

    def hands(y: float, dz: float = 0.0) -> dict[str, np.ndarray]:
        return {"left": np.array([gx, y, gz + dz]), "right": np.array([gx, -y, gz + dz])}

    opened = arm_reach(model, home, hands(s + rh + OPEN, 0.02))
    inward = {"left": [0.0, -SQUEEZE, 0.0], "right": [0.0, SQUEEZE, 0.0]}
    touch = arm_reach(model, opened, hands(s + rh))
    grip = arm_press(model, touch, inward)
    raised = arm_press(model, arm_reach(model, touch, hands(s + rh, RAISE[req.skill])), inward)
    released = arm_reach(model, grip, hands(s + rh + OPEN))
    sway = _sway(model, raised)
    phases += [arms("open", opened), Phase("align", "align", gx - xc, PUSH_SPEED), arms("grasp", grip, "grip"),
               arms("raise", raised, "grip", LIFT_SPEED),
               replace(arms("settle", raised, "settle"), sway=sway)]
    back_off, at_release = 0.0, approach
    if req.skill in CARRY_SKILLS:
        carry, back_off = _carry(req, approach, xc, turned)
        at_release = back_off + approach
        phases += carry + [replace(arms("steady", raised, "settle"), sway=sway)]
    else:  # put the cube down where it was (the grip line back over the centre it was grasped at), or
        # open the hands where they are if the grasp holds nothing (SLIPPED_SKIP; a carry fails instead)
        let_go = arm_reach(model, raised, hands(s + rh + OPEN, RAISE[req.skill]))
        phases += [Phase("put back", "align", 0.0, PUSH_SPEED, limit=req.reach, goal_once=True), replace(arms("resettle", raised, "settle"), sway=sway),
                   arms("let go", let_go)]
    # the open hands back away from the cube before they swing home: a cube left leaning on a hand
    # (a grasp that slipped) would otherwise block the arm
    phases += [arms("lower", grip, "unload", LIFT_SPEED), arms("release", released),
               Phase("clear", "drive", at_release - CLEAR, PUSH_SPEED), arms("home", home),
               Phase("back off", "drive", back_off)]
    return phases


def _carry(req: ManipulationRequest, approach: float, xc: float, turned: float) -> tuple[list[Phase], float]:
    """The drive that carries a raised cube from ``xc`` ahead of the axle (after ``approach``) to
    hang above ``req.place``, and the odometry travel to back off to (the observing range in front
    of the placed cube).  In the frame after the "face" turn: back off to W0 = A - (b, 0), drive
    through the ``req.via`` waypoints to W1 = P - b h, turn to the place heading h and drive in to
    P = T - xc h (h: ``req.place_heading``, default the heading kept).  A leg whose goal lies behind
    is driven backwards, still facing ahead.  Drive amounts are odometry travel since the skill
    began (:class:`Phase`); turns are relative to the heading at the phase's start.  ``turned``: the
    "face" turn made (0 when the bearing was too small to turn for)."""
    c, s = math.cos(-turned), math.sin(-turned)

    def rot(v) -> np.ndarray:  # the request's frame -> the frame after "face"
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]], float)

    target = rot(req.place)
    hd = 0.0 if math.isnan(req.place_heading) else math.remainder(req.place_heading - turned, 2 * math.pi)
    h = np.array([math.cos(hd), math.sin(hd)])
    b = CARRY_BACK
    pos, heading, travel = np.array([approach - b, 0.0]), 0.0, approach - b
    phases = [Phase("carry back", "drive", travel, CARRY_SPEED)]
    for w in [*(rot(v) for v in req.via), target - (xc + b) * h]:
        d = w - pos
        across = float(np.linalg.norm(d))
        if across <= 0.01:
            continue
        phi = math.remainder(math.atan2(d[1], d[0]) - heading, 2 * math.pi)
        if abs(phi) > math.radians(100.0):  # behind: drive there backwards, still facing ahead
            phi = math.remainder(phi + math.pi, 2 * math.pi)
            across = -across
        travel += across
        if abs(phi) > 1e-3:
            phases.append(Phase("carry turn", "turn", phi))
        phases.append(Phase("carry", "drive", travel, CARRY_SPEED))
        heading, pos = math.remainder(heading + phi, 2 * math.pi), w
    face = math.remainder(hd - heading, 2 * math.pi)
    if abs(face) > 1e-3:
        phases.append(Phase("carry face", "turn", face))
    travel += b
    phases.append(Phase("carry in", "drive", travel, CARRY_SPEED))
    return phases, travel - approach  # "steady" (a settle above the target) is added by the caller


def _skipped(name: str, st: ManipulationStatus) -> bool:
    """Whether the phase ``name`` is passed over for how the raise left the cube: "let go" unless
    it slipped (:data:`SLIPPED_SKIP`), the put-back unless it hangs still (:data:`UNSETTLED_SKIP`)."""
    if name == "let go":
        return not st.slipped
    return st.slipped and name in SLIPPED_SKIP or not st.settled and name in UNSETTLED_SKIP


def _cut_by_table(req: ManipulationRequest) -> bool:
    """Whether the table leaves a PUSH less travel (``req.reach``) than its push would drive."""
    return req.skill == "PUSH" and req.reach < req.range - STANDOFF["PUSH"] + PUSH_GAP + PUSH_DISTANCE


def _blocked(st: ManipulationStatus, x: float, t: float) -> bool:
    """Whether a (forward) guarded drive's odometry ``x`` has passed its farthest advance by less
    than :data:`BLOCKED_MOVE` for :data:`BLOCKED_TIME` (updating that advance, ``st.moved_x`` /
    ``st.moved_t``): a robot rocking against what blocks it makes no progress."""
    if x - st.moved_x > BLOCKED_MOVE:
        st.moved_x, st.moved_t = x, t
    return t - st.moved_t > BLOCKED_TIME


def _align_goal(phase: Phase, st: ManipulationStatus, travelled: float, miss: float) -> float:
    """The odometry travel an "align" phase servos to: where the hands' ``miss`` says, within the
    phase's :attr:`~Phase.limit` (the table).  A :attr:`~Phase.goal_once` phase (the put-back) keeps
    the goal it sensed first (``st.align_goal``): re-sensed every tick, the hands' reach swung with
    the cube the drive itself set swinging and the drive chased it (Table 5.2 episode, hand-built
    trial 0: 3 s of chasing left the hands 11 cm past the grasp, and the robot fell over its wheels
    against the table)."""
    if phase.goal_once and not math.isnan(st.align_goal):
        return st.align_goal
    goal = min(travelled + miss, max(phase.limit, travelled))  # a base already past its limit stays
    if phase.goal_once:
        st.align_goal = float(goal)
    return goal


def windowed_load(felt: tuple, mass: float, n: int) -> tuple[tuple, float]:
    """The last ``n`` masses felt, ``mass`` appended, and their mean (a box filter: a load that
    comes on is told in full after ``n`` samples; a swing of period ``n`` samples averages out)."""
    window = (*felt, float(mass))[-n:]
    return window, sum(window) / len(window)


def told_mass(phase: str, window_mean: float, st: ManipulationStatus) -> float:
    """The payload mass [kg] the balancer is told in ``phase`` (Sec. 3.4): the window's mean of the
    load felt (:data:`PAYLOAD_WINDOW`), except while a held cube is put back (:data:`KNOWN_LOAD`),
    when it is the weight the settle measured (``st.load`` [N])."""
    if phase in KNOWN_LOAD and not st.slipped:
        return st.load / GRAVITY
    return window_mean


def holds(felt: tuple) -> bool:
    """Whether the grasp holds a cube, by the masses ``felt`` over the last window
    (:func:`windowed_load`): one pulled :data:`DROPPED` at least once (a cube swinging in the grip
    pulls within any window, though a single sample may read nothing)."""
    return GRAVITY * max(felt, default=0.0) >= DROPPED


def _sway(model, q: dict[str, float], dx: float = 1e-3) -> tuple:
    """d(arm joint angles) / d(both hands' x), from the arms' Jacobians at ``q`` (:func:`arm_press`)."""
    moved = arm_press(model, q, {"left": [dx, 0.0, 0.0], "right": [dx, 0.0, 0.0]})
    return tuple((j, (moved[j] - q[j]) / dx) for s in SIDES for j in arm_joints(s))


class ManipulationSkill(LeafSystem):
    """Ports in: ``planar_state`` (6), ``joint_encoders`` (the sensors' 2n), ``wrist_wrenches``
    (12), ``request`` (:class:`ManipulationRequest`); out: ``command`` ``[v, omega]``,
    ``desired_state`` (the robot's PD targets, the arms moving, every other joint held),
    ``payload`` ``[m, x, z]`` (the load felt at the wrists over :data:`PAYLOAD_WINDOW`, or the
    settled weight while a cube is put back, :func:`told_mass`, for the COM compensator) and
    ``status`` (:class:`ManipulationStatus`)."""

    def __init__(self, model, joint_names: list[str], home_targets: np.ndarray, home_joints: dict[str, float],
                 period: float = 0.01):
        super().__init__()
        self._model, self._names = model, list(joint_names)
        self._home = dict(home_joints)
        plant = model.plant
        self._actuated = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(model.instance)]
        self._arm = [j for s in SIDES for j in arm_joints(s)]
        self._arm_in_targets = [self._actuated.index(j) for j in self._arm]
        self._arm_in_encoders = [self._names.index(j) for j in self._arm]
        self._roll_in_targets = [self._actuated.index(f"{side}_shoulder_roll") for side in SIDES]
        self._roll_in_arm = [self._arm.index(f"{side}_shoulder_roll") for side in SIDES]
        self._n_act = len(self._actuated)
        self._home_targets = np.asarray(home_targets, float)
        self._plans: dict = {}
        self._kin = plant.CreateDefaultContext()
        self._state_in = self.DeclareVectorInputPort("planar_state", 6)
        self._enc = self.DeclareVectorInputPort("joint_encoders", 2 * len(self._names))
        self._wrench = self.DeclareVectorInputPort("wrist_wrenches", 12)
        self._request = self.DeclareAbstractInputPort("request", AbstractValue.Make(ManipulationRequest()))
        self._status = self.DeclareAbstractState(AbstractValue.Make(ManipulationStatus()))
        # discrete state: [v, omega, arm targets (8), arm target rates (8), payload (m, x, z), pitch offset]
        n = len(self._arm)
        q_home = self._home_targets[self._arm_in_targets]
        self._xd = self.DeclareDiscreteState(np.concatenate([[0.0, 0.0], q_home, np.zeros(n), np.zeros(3), [0.0]]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        self._period = float(period)
        self._window = max(1, round(PAYLOAD_WINDOW / self._period))
        held = {self.xd_ticket()}
        self.DeclareVectorOutputPort("command", 2, lambda c, o: o.SetFromVector(c.get_discrete_state(0).value()[:2]),
                                     prerequisites_of_calc=held)
        self.DeclareVectorOutputPort("desired_state", 2 * self._n_act, self._desired, prerequisites_of_calc=held)
        self.DeclareVectorOutputPort("payload", 3, self._payload_out, prerequisites_of_calc=held)
        self.DeclareAbstractOutputPort("status", lambda: AbstractValue.Make(ManipulationStatus()),
                                       lambda c, o: o.set_value(c.get_abstract_state(int(self._status)).get_value()),
                                       prerequisites_of_calc={self.abstract_state_ticket(self._status)})

    def plan(self, req: ManipulationRequest) -> list[Phase]:
        if req not in self._plans:
            self._plans[req] = manipulation_plan(self._model, self._home, req)
        return self._plans[req]

    def _desired(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(0).value()
        n = len(self._arm)
        d = self._home_targets.copy()
        d[self._arm_in_targets] = x[2:2 + n]
        d[self._n_act + np.asarray(self._arm_in_targets)] = x[2 + n:2 + 2 * n]
        d[self._roll_in_targets] += x[-1]  # hold the arms' world orientation against the lean
        output.SetFromVector(d)

    def _payload_out(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(0).value()[-4:-1])

    def _pitch_offset(self, st: ManipulationStatus, s) -> float:
        """The body's lean beyond the one the arm targets were solved at (Sec. 3.4: the balancer
        re-leans as loads come and go).  Added to both shoulder rolls, whose axes are parallel to
        the pitch axis, it keeps each hand's height: leaning into a push no longer drags the hand
        down the face (0 while idle)."""
        if st.phase < 0 or st.done or math.isnan(st.pitch_from):
            return 0.0
        return float(np.clip(s[1] - st.pitch_from, -0.2, 0.2))

    def _sensed_pose(self, context):
        """The kinematics context posed as the robot senses itself: the base on the axle at the
        origin, pitched by the IMU, the joints at their encoders' angles."""
        model, ctx = self._model, self._kin
        enc = self._enc.Eval(context)
        pitch = float(self._state_in.Eval(context)[1])
        model.plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(pitch), [0, 0, 0]))
        model.set_joint_positions(ctx, dict(zip(self._names, enc[:len(self._names)])))
        return ctx

    def _wrists(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(the forces the forearms give both hands, summed, world axes [N]; the midpoint of the hand
        centres, base frame [m]): the wrist sensors' forces (hand frame) turned to the world by the
        robot's own kinematics (joint encoders, the IMU's pitch).  Its ``[2]`` is the vertical load:
        the hands' weight plus any payload."""
        model, ctx = self._model, self._sensed_pose(context)
        w = self._wrench.Eval(context)
        total = np.zeros(3)
        for k, side in enumerate(SIDES):
            R_WH = model.plant.EvalBodyPoseInWorld(ctx, model.body(f"{side}_hand")).rotation().matrix()
            total += R_WH @ w[6 * k + 3:6 * k + 6]
        return total, self._hands_mid(ctx, model.base.body_frame())

    def _hands_ahead(self, context) -> float:
        """How far ahead of the axle the hands' centres are, on average, level [m]: the robot's own
        kinematics (joint encoders, the IMU's pitch), as :meth:`_wrists` senses them."""
        return float(self._hands_mid(self._sensed_pose(context), self._model.plant.world_frame())[0])

    def _hands_mid(self, ctx, frame) -> np.ndarray:
        """The midpoint of the two hands' sphere centres in ``frame``, posed as ``ctx`` [m]."""
        model, rh = self._model, self._model.layout.hand_radius
        return np.mean([model.plant.CalcPointsPositions(ctx, model.body(f"{s}_hand").body_frame(), [0.0, 0.0, -rh],
                                                        frame).ravel() for s in SIDES], axis=0)

    def _update(self, context, state) -> None:
        t = context.get_time()
        s = self._state_in.Eval(context)
        req: ManipulationRequest = self._request.Eval(context)
        st: ManipulationStatus = replace(context.get_abstract_state(int(self._status)).get_value())
        st.phase_times = list(st.phase_times)
        x = np.array(context.get_discrete_state(0).value())
        n = len(self._arm)
        q_ref, cmd, rate, payload = x[2:2 + n].copy(), np.zeros(2), np.zeros(n), np.zeros(3)
        carrying, told = False, 0.0  # the wrists sampled this tick; the mass told
        if req.id > 0 and req.id != st.id and req.skill in SKILLS:
            st = ManipulationStatus(id=req.id, skill=req.skill, phase=0, t_start=t, phase_t0=t, psi0=float(s[2]),
                                    x0=float(s[0]), x_start=float(s[0]), q_from=tuple(q_ref.tolist()),
                                    cube_range=float(req.range), moved_x=float(s[0]), moved_t=t,
                                    blocked="table" if _cut_by_table(req) else "",
                                    pitch_from=balance_pitch(self._model, self._home, level_head=False))
            try:
                self.plan(req)
            except ReachError as e:
                st.failure, st.done, st.t_end = f"out of reach: {e}", True, t
        felt: list = []

        def feel() -> tuple[np.ndarray, np.ndarray]:  # the wrists, sensed at most once a tick
            if not felt:
                felt.append(self._wrists(context))
            return felt[0]

        if st.phase >= 0 and not st.done:
            phases = self.plan(req)
            while st.phase < len(phases):
                phase = phases[st.phase]
                cmd, q_ref, rate, finished = self._control(phase, st, s, context, feel, t)
                if phase.name in CARRYING:  # the cube in the hands: tell the balancer (Sec. 3.4)
                    force, mid = feel()
                    if not carrying:  # one sample a tick, however many phases it passes
                        st.felt, told = windowed_load(st.felt, max(0.0, force[2] - st.load0) / GRAVITY, self._window)
                        told = told_mass(phase.name, told, st)
                        carrying = True
                    payload = np.array([told, mid[0], mid[2]])
                if st.failure:
                    st.done, st.t_end = True, t
                    break
                if phase.name in CARRIED and not holds(st.felt):  # checked every tick, over the window
                    st.failure, st.done, st.t_end = "cube dropped while carried", True, t
                    break
                if not finished:
                    if t - st.phase_t0 > PHASE_TIMEOUT:
                        st.failure, st.done, st.t_end = f"stalled in phase '{phase.name}'", True, t
                    break
                if phase.name == "settle":  # one sample of a swinging cube's load reads 0-2x its weight:
                    st.load = GRAVITY * told  # the weight is the window's mean
                    held = holds(st.felt)
                    if not held and req.skill in CARRY_SKILLS:
                        st.failure, st.done, st.t_end = "cube dropped", True, t
                        break
                    # the cube left the grip (or leans on the table, half held): an outcome for the ATG to
                    # weigh, not a failure; open the hands where they are (SLIPPED_SKIP)
                    st.slipped = not held
                    st.settled = t - st.settle_t > SETTLE_TIME
                st.phase_times.append((phase.name, t))
                st.phase += 1
                st.phase_t0, st.psi0, st.x0, st.q_from = t, float(s[2]), float(s[0]), tuple(q_ref.tolist())
                st.moved_x, st.moved_t = float(s[0]), t
                if phase.kind == "arms" and not _skipped(phase.name, st):
                    st.pitch_from = phase.pitch  # (a skipped phase left the targets, so their pitch, as they were)
                nxt = phases[st.phase] if st.phase < len(phases) else None
                if nxt is None or nxt.kind != "arms" and not _skipped(nxt.name, st):
                    st.x_hold = math.nan  # a drive moves the base on purpose (a skipped one does not)
                elif nxt.guard in HOLD_GUARDS and math.isnan(st.x_hold):
                    st.x_hold = float(s[0])  # where the hands close on the cube
                if nxt is not None and nxt.guard == "settle":  # a fresh wait for the cube to hang still and a
                    st.settle_force, st.pivot = (), 0.0  # fresh anti-sway: the shift so far is in its start targets
                if st.phase < len(phases) and phases[st.phase].name == "grasp":
                    st.load0 = float(feel()[0][2])  # the free hands' own weight
                cmd, rate = np.zeros(2), np.zeros(n)
            if st.phase >= len(phases) and not st.done:
                st.done, st.t_end = True, t
        if not carrying:
            st.felt = ()
        state.get_mutable_abstract_state(int(self._status)).set_value(st)
        state.get_mutable_discrete_state().get_mutable_vector(0).SetFromVector(
            np.concatenate([cmd, q_ref, rate, payload, [self._pitch_offset(st, s)]]))

    def _control(self, phase: Phase, st: ManipulationStatus, s, context, feel, t: float):
        """(command, arm targets, their rates, finished) for the phase now; ``feel()`` senses the wrists."""
        n = len(self._arm)
        q_from = np.asarray(st.q_from)
        x, psi, xd, psid = s[0], s[2], s[3], s[5]
        if phase.kind == "turn":
            cmd, done = turn_command(st.psi0 + phase.amount, psi, psid)
            return cmd, q_from, np.zeros(n), done
        if phase.kind == "drive":
            cmd, done = line_command(phase.amount, x - st.x_start, xd, st.psi0, psi, speed=phase.speed)
            if phase.guard and not done and _blocked(st, float(x), t):
                st.blocked = phase.name
                return np.zeros(2), q_from, np.zeros(n), True
            return cmd, q_from, np.zeros(n), done
        if _skipped(phase.name, st):
            return np.zeros(2), q_from, np.zeros(n), True
        if phase.kind == "align":
            travelled = x - st.x_start
            miss = (st.cube_range - travelled + phase.amount) - self._hands_ahead(context)
            if not math.isfinite(miss):
                st.failure = f"align: the hands' miss of the grasp point is {miss} (range {st.cube_range})"
                return np.zeros(2), q_from, np.zeros(n), True
            if phase.name == "align":  # (not the put-back's)
                if math.isnan(st.align_miss):
                    st.align_miss = float(miss)
                st.align_left = float(miss)
            cmd, done = line_command(_align_goal(phase, st, travelled, miss), travelled, xd, st.psi0, psi,
                                     speed=phase.speed, tol=ALIGN_TOL)
            return cmd, q_from, np.zeros(n), done or t - st.phase_t0 > ALIGN_TIME
        goal = np.array([dict(phase.targets)[j] for j in self._arm])
        span = float(np.max(np.abs(goal - q_from))) / (phase.arm_speed or ARM_SPEED)
        f = 1.0 if span <= 0 else min(1.0, (t - st.phase_t0) / span)
        q_ref = q_from + f * (goal - q_from)
        rate = (goal - q_from) / span if 0 < f < 1.0 else np.zeros(n)
        hold = np.zeros(2)  # stay put while the arms work: the balancer holds its reference
        if phase.guard in HOLD_GUARDS and math.isfinite(st.x_hold):  # ... and against a load, the odometry
            err = st.x_hold - x
            if abs(err) > HOLD_DEADBAND:
                hold = np.array([float(np.clip(HOLD_GAIN * err, -HOLD_SPEED, HOLD_SPEED)), 0.0])
        if phase.guard == "unload" and feel()[0][2] - st.load0 < UNLOAD * st.load:
            return hold, q_ref, np.zeros(n), True  # the table carries the cube again
        if phase.guard == "settle":  # hold until the cube in the hands has stopped swinging (damping it)
            force = feel()[0]
            heading = np.array([math.cos(psi), math.sin(psi), 0.0])
            fx = float(force @ heading)
            st.pivot = float(np.clip(st.pivot + self._period * (-SWAY_GAIN * fx - st.pivot / SWAY_LEAK),
                                     -SWAY_MAX, SWAY_MAX))
            sway = dict(phase.sway)
            q_ref = q_ref + st.pivot * np.array([sway.get(j, 0.0) for j in self._arm])
            if not st.settle_force or np.linalg.norm(force - st.settle_force) > SETTLED:
                st.settle_force, st.settle_t = tuple(force.tolist()), t
            return hold, q_ref, np.zeros(n), t - st.settle_t > SETTLE_TIME or t - st.phase_t0 > SETTLE_MAX
        if f < 1.0:
            return hold, q_ref, rate, False
        enc = self._enc.Eval(context)
        q, qd = enc[self._arm_in_encoders], enc[len(self._names) + np.asarray(self._arm_in_encoders)]
        if np.max(np.abs(qd)) > ARM_STOPPED and not (phase.guard and t - st.phase_t0 - span > CREEP_MAX):
            return hold, q_ref, np.zeros(n), False
        aimed = goal.copy()  # where the PD is driving the arm: the shoulder rolls follow the lean
        aimed[self._roll_in_arm] += self._pitch_offset(st, s)
        if not phase.guard and np.max(np.abs(q - aimed)) > ARM_ARRIVED:
            worst = self._arm[int(np.argmax(np.abs(q - aimed)))]
            st.failure = f"arm blocked in phase '{phase.name}': {worst} stopped {abs(q - aimed).max():.2f} rad short"
        return hold, q_ref, np.zeros(n), True

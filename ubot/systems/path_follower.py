"""Following a planned path while balancing: dead reckoning and pure pursuit (Sec. 6.2, 3.3.1).

The lattice planner (:mod:`ubot.navigation.astar`) returns a path of cell centres with
headings; a balancing uBot follows it through the balancer's ``command`` ``[v, omega]``
(Sec. 3.3.1) -- it cannot move sideways, so the path is tracked by steering.

* **Pose estimate** (dead reckoning on the balance estimator's odometry, Sec. 3.1.2.3):
  at every update ``X += dx cos(psi_mid)``, ``Y += dx sin(psi_mid)`` with ``dx`` the wheel
  travel since the last update and ``psi_mid`` the heading halfway through it.  Nothing
  else: wheel slip and the balancer's lean show up as real pose errors.
* **Pure pursuit** (Coulter 1992): the target point lies ``lookahead`` metres of path
  beyond the point of the path closest to the estimate; with ``alpha`` its bearing in the
  robot frame and ``d`` its distance, ``omega = 2 v sin(alpha) / d`` at the plan's speed ``v`` (Table
  6.1: 0.3 m in 0.6 s, the experiments' 0.5 m/s, Sec. 3.3.4.1), slowing to a stop over
  the end at ``decel`` (``v <= sqrt(2 decel d)``, d shortened by the distance the robot
  covers in ``stop_lead`` at its present speed: a balancer must lean back before it slows).  A bearing beyond ``turn_in_place`` (the path's in-place
  rotations, or a start facing away) is turned in place at the plan's 0.6 rad/s first.
* **Done** when the estimate has reached the line through the path's end across its last
  segment (within ``goal_tol / 2``), has turned in place to ``final_yaw`` if one is asked
  for (e.g. to face along a posture segment), and the robot is still (never on a timer: the
  duration emerges from the controllers).

The follower also reports the cross-track error (estimate to the nearest path point) and
the path's remaining length; :mod:`ubot.diagrams.mobility` re-plans when the error passes
its bound or the map changes under the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from .balancer import EXPERIMENT_SPEED, EXPERIMENT_TURN_RATE

__all__ = ["PursuitParams", "PathFollower", "FollowerStatus", "pursuit_command", "path_arclength", "closest_on_path",
           "point_at", "to_go"]


@dataclass(frozen=True)
class PursuitParams:
    speed: float = EXPERIMENT_SPEED  # m/s
    turn_rate: float = EXPERIMENT_TURN_RATE  # rad/s, turning in place
    lookahead: float = 0.4  # m
    decel: float = 0.4  # m/s^2, the approach: v <= sqrt(2 decel d) at d metres from the end
    stop_lead: float = 0.4  # s, the balancer's lag behind its speed reference (d is shortened by it)
    min_speed: float = 0.08  # m/s, the slowest approach
    turn_in_place: float = math.radians(50.0)
    heading_gain: float = 2.0  # 1/s, the in-place turn's proportional gain below the rate limit
    goal_tol: float = 0.08  # m: stop within half of it before the end line (estimate)
    still_speed: float = 0.03  # m/s
    yaw_tol: float = math.radians(1.5)  # the final heading reached


@dataclass
class FollowerStatus:
    """The follower's abstract state."""
    path: np.ndarray  # (N, 2) waypoints [m]
    s: np.ndarray  # (N,) arc length at each waypoint
    index: int = 0  # closest waypoint so far (progress only grows)
    pose: tuple = (0.0, 0.0, 0.0)  # dead-reckoned (X, Y, yaw)
    last_x: float = 0.0  # odometry travel at the last update
    last_psi: float = 0.0
    done: bool = False
    cross_track: float = 0.0
    max_cross_track: float = 0.0
    t_done: float = math.nan
    revision: int = 0  # bumped by every new path
    final_yaw: float | None = None  # turn in place to this heading [rad] at the end (None: as it arrives)
    at_end: bool = False  # the end line reached; turning to final_yaw if one is set


def path_arclength(path: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d)])


def closest_on_path(path: np.ndarray, s: np.ndarray, p: np.ndarray, start: int = 0,
                    window: float = 1.5) -> tuple[int, float, float]:
    """(segment index i, arc length at the foot, distance) of the point of the path
    nearest ``p`` among the segments from ``start`` within ``window`` metres of path."""
    best = (start, float(s[start]), math.inf)
    i = start
    while i < len(path) - 1 and s[i] - s[start] <= window:
        a, b = path[i], path[i + 1]
        ab = b - a
        L2 = float(ab @ ab)
        t = 0.0 if L2 == 0.0 else float(np.clip((p - a) @ ab / L2, 0.0, 1.0))
        d = float(np.linalg.norm(a + t * ab - p))
        if d < best[2] - 1e-12:
            best = (i, float(s[i] + t * math.sqrt(L2)), d)
        i += 1
    if len(path) == 1:
        best = (0, 0.0, float(np.linalg.norm(path[0] - p)))
    return best


def point_at(path: np.ndarray, s: np.ndarray, arc: float) -> np.ndarray:
    """The path's point at arc length ``arc``; beyond the end, on the last segment's line."""
    if arc <= float(s[-1]) or len(path) < 2:
        arc = min(max(arc, 0.0), float(s[-1]))
        return np.array([np.interp(arc, s, path[:, 0]), np.interp(arc, s, path[:, 1])])
    return path[-1] + (arc - float(s[-1])) * end_direction(path)


def end_direction(path: np.ndarray) -> np.ndarray:
    """Unit direction of the path's last segment of non-zero length (+x for a single point)."""
    for k in range(len(path) - 1, 0, -1):
        d = path[k] - path[k - 1]
        n = float(np.linalg.norm(d))
        if n > 1e-9:
            return d / n
    return np.array([1.0, 0.0])


def to_go(pose, path: np.ndarray) -> float:
    """Signed distance [m] to the path's end along its last direction (< 0: past the end line)."""
    return float((path[-1] - np.asarray(pose[:2])) @ end_direction(path))


def pursuit_command(pose, path: np.ndarray, s: np.ndarray, arc: float, p: PursuitParams,
                    speed_now: float = 0.0) -> tuple[float, float]:
    """``(v, omega)`` towards the point ``lookahead`` beyond arc length ``arc`` (see the
    module docstring); past the path's end the target runs on along its last segment, so
    the steering stays calm while the robot stops on the end line."""
    x, y, yaw = pose
    target = point_at(path, s, arc + p.lookahead)
    dx, dy = target[0] - x, target[1] - y
    dist = math.hypot(dx, dy)
    if dist < 1e-6:
        return 0.0, 0.0
    alpha = math.atan2(dy, dx) - yaw
    alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
    if abs(alpha) > p.turn_in_place:
        return 0.0, float(np.clip(p.heading_gain * alpha, -p.turn_rate, p.turn_rate))
    remaining = float(s[-1]) - arc if float(s[-1]) - arc > p.lookahead else to_go(pose, path)
    remaining = max(remaining - abs(speed_now) * p.stop_lead, 0.0)  # where the robot will be once it reacts
    v = min(p.speed, math.sqrt(2.0 * p.decel * remaining))
    v = max(v, p.min_speed) * math.cos(alpha)  # slow while the bearing is large
    omega = 2.0 * v * math.sin(alpha) / dist
    return float(v), float(np.clip(omega, -p.turn_rate * 2, p.turn_rate * 2))


class PathFollower(LeafSystem):
    """Inputs ``planar_state`` (6, the balance estimator's); outputs ``command`` ``[v, omega]``
    and ``pose_estimate`` ``[X, Y, yaw]``.  The path lives in the abstract state: set it
    with :meth:`set_path` (from a diagram context), e.g. after a re-plan."""

    def __init__(self, path_xy, start_pose, params: PursuitParams = PursuitParams(), period: float = 0.01,
                 final_yaw: float | None = None):
        super().__init__()
        self.params = params
        self.period = float(period)
        path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
        if len(path) < 1 or not np.isfinite(path).all():
            raise ValueError(f"path of {len(path)} waypoints: needs >= 1 finite (x, y)")
        self._state_in = self.DeclareVectorInputPort("planar_state", 6)
        status = FollowerStatus(path, path_arclength(path), pose=tuple(float(v) for v in start_pose),
                                final_yaw=final_yaw)
        self._status = self.DeclareAbstractState(AbstractValue.Make(status))
        self._command = self.DeclareDiscreteState(2)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareVectorOutputPort("pose_estimate", 3, self._pose_out,
                                     prerequisites_of_calc={self.abstract_state_ticket(self._status)})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)

    def status(self, context) -> FollowerStatus:
        return context.get_abstract_state(self._status).get_value()

    def set_path(self, context, path_xy, final_yaw: float | None = None) -> None:
        """Follow ``path_xy`` from now on (the pose estimate carries over), ending turned
        to ``final_yaw`` [rad] if given."""
        old = self.status(context)
        path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
        new = FollowerStatus(path, path_arclength(path), 0, old.pose, old.last_x, old.last_psi,
                             max_cross_track=old.max_cross_track, revision=old.revision + 1, final_yaw=final_yaw)
        context.get_mutable_abstract_state(self._status).set_value(new)

    def _initialise(self, context, state) -> None:
        s = self._state_in.Eval(context)
        st = self.status(context)
        st.last_x, st.last_psi = float(s[0]), float(s[2])
        state.get_mutable_abstract_state(self._status).set_value(st)

    def _pose_out(self, context, output: BasicVector) -> None:
        output.SetFromVector(np.array(self.status(context).pose))

    def _update(self, context, state) -> None:
        st: FollowerStatus = self.status(context)
        s = self._state_in.Eval(context)
        x, psi, xdot, psidot = float(s[0]), float(s[2]), float(s[3]), float(s[5])
        X, Y, yaw = st.pose
        dx, dpsi = x - st.last_x, psi - st.last_psi
        mid = yaw + 0.5 * dpsi
        st.pose = (X + dx * math.cos(mid), Y + dx * math.sin(mid), yaw + dpsi)
        st.last_x, st.last_psi = x, psi
        p = self.params
        here = np.array(st.pose[:2])
        i, arc, d = closest_on_path(st.path, st.s, here, st.index)
        st.index, st.cross_track = i, d
        st.max_cross_track = max(st.max_cross_track, d)
        to_end = float(np.linalg.norm(st.path[-1] - here))
        if st.done:
            v, w = 0.0, 0.0
        elif st.at_end or (to_go(st.pose, st.path) <= p.goal_tol / 2 and to_end <= p.lookahead) \
                or to_end <= p.goal_tol / 4:
            st.at_end = True  # on (or past) the end line, or on the end point
            err = 0.0 if st.final_yaw is None else (st.final_yaw - st.pose[2] + math.pi) % (2 * math.pi) - math.pi
            v = 0.0
            w = 0.0 if abs(err) < p.yaw_tol else float(np.clip(p.heading_gain * err, -p.turn_rate, p.turn_rate))
            if w == 0.0 and abs(xdot) < p.still_speed and abs(psidot) < 0.05:
                st.done, st.t_done = True, float(context.get_time())
        else:
            v, w = pursuit_command(st.pose, st.path, st.s, arc, p, xdot)
        state.get_mutable_abstract_state(self._status).set_value(st)
        state.get_mutable_discrete_state(self._command).set_value(np.array([v, w]))

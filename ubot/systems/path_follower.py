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
  robot frame, ``omega = 2 v sin(alpha) / lookahead`` at the plan's speed ``v`` (Table
  6.1: 0.3 m in 0.6 s, the experiments' 0.5 m/s, Sec. 3.3.4.1), slowing to a stop over
  the last ``slow_down`` metres.  A bearing beyond ``turn_in_place`` (the path's in-place
  rotations, or a start facing away) is turned in place at the plan's 0.6 rad/s first.
* **Done** when the estimate is within ``goal_tol`` of the path's end and the robot is
  still (never on a timer: the duration emerges from the controllers).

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

__all__ = ["PursuitParams", "PathFollower", "FollowerStatus", "pursuit_command", "path_arclength", "closest_on_path"]


@dataclass(frozen=True)
class PursuitParams:
    speed: float = EXPERIMENT_SPEED  # m/s
    turn_rate: float = EXPERIMENT_TURN_RATE  # rad/s, turning in place
    lookahead: float = 0.4  # m
    slow_down: float = 0.5  # m before the end
    min_speed: float = 0.06  # m/s, the slowest approach
    turn_in_place: float = math.radians(50.0)
    heading_gain: float = 2.0  # 1/s, the in-place turn's proportional gain below the rate limit
    goal_tol: float = 0.04  # m, the path's end reached (estimate)
    still_speed: float = 0.03  # m/s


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
    arc = min(max(arc, 0.0), float(s[-1]))
    return np.array([np.interp(arc, s, path[:, 0]), np.interp(arc, s, path[:, 1])])


def pursuit_command(pose, path: np.ndarray, s: np.ndarray, arc: float, p: PursuitParams) -> tuple[float, float]:
    """``(v, omega)`` towards the point ``lookahead`` beyond arc length ``arc`` (see the
    module docstring); the goal itself once less than ``lookahead`` remains."""
    x, y, yaw = pose
    remaining = float(s[-1]) - arc
    target = point_at(path, s, arc + p.lookahead)
    dx, dy = target[0] - x, target[1] - y
    dist = math.hypot(dx, dy)
    if dist < 1e-6:
        return 0.0, 0.0
    alpha = math.atan2(dy, dx) - yaw
    alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
    if abs(alpha) > p.turn_in_place and (remaining > p.goal_tol or dist > p.goal_tol):
        return 0.0, float(np.clip(p.heading_gain * alpha, -p.turn_rate, p.turn_rate))
    to_end = math.hypot(path[-1, 0] - x, path[-1, 1] - y)
    v = p.speed * min(1.0, max(to_end, 0.0) / p.slow_down) if remaining < p.slow_down + p.lookahead else p.speed
    v = max(v, p.min_speed) * math.cos(alpha)  # slow while the bearing is large
    omega = 2.0 * v * math.sin(alpha) / max(min(dist, p.lookahead), 1e-3)
    return float(v), float(np.clip(omega, -p.turn_rate * 2, p.turn_rate * 2))


class PathFollower(LeafSystem):
    """Inputs ``planar_state`` (6, the balance estimator's); outputs ``command`` ``[v, omega]``
    and ``pose_estimate`` ``[X, Y, yaw]``.  The path lives in the abstract state: set it
    with :meth:`set_path` (from a diagram context), e.g. after a re-plan."""

    def __init__(self, path_xy, start_pose, params: PursuitParams = PursuitParams(), period: float = 0.01):
        super().__init__()
        self.params = params
        self.period = float(period)
        path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
        if len(path) < 1 or not np.isfinite(path).all():
            raise ValueError(f"path of {len(path)} waypoints: needs >= 1 finite (x, y)")
        self._state_in = self.DeclareVectorInputPort("planar_state", 6)
        status = FollowerStatus(path, path_arclength(path), pose=tuple(float(v) for v in start_pose))
        self._status = self.DeclareAbstractState(AbstractValue.Make(status))
        self._command = self.DeclareDiscreteState(2)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareVectorOutputPort("pose_estimate", 3, self._pose_out,
                                     prerequisites_of_calc={self.abstract_state_ticket(self._status)})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)

    def status(self, context) -> FollowerStatus:
        return context.get_abstract_state(self._status).get_value()

    def set_path(self, context, path_xy) -> None:
        """Follow ``path_xy`` from now on (the pose estimate carries over)."""
        old = self.status(context)
        path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
        new = FollowerStatus(path, path_arclength(path), 0, old.pose, old.last_x, old.last_psi,
                             revision=old.revision + 1)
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
        elif to_end <= p.goal_tol and float(st.s[-1]) - arc <= p.lookahead:
            v, w = 0.0, 0.0
            if abs(xdot) < p.still_speed and abs(psidot) < 0.05:
                st.done, st.t_done = True, float(context.get_time())
        else:
            v, w = pursuit_command(st.pose, st.path, st.s, arc, p)
        state.get_mutable_abstract_state(self._status).set_value(st)
        state.get_mutable_discrete_state(self._command).set_value(np.array([v, w]))

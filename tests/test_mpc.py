"""``ubot.mpc``: the condensed linear MPC on a double integrator, where the answer is known.

Without active constraints, a horizon-N MPC whose terminal cost is the discrete Riccati
solution P is the infinite-horizon LQR: every planned input is ``u_k = -K z_k``.  With a
binding input bound it must beat any other feasible plan (here: the clipped LQR), and a
soft state bound must hold up to its slack.
"""

import numpy as np
import pytest
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from ubot.mpc import CondensedLinearMpc
from ubot.mpc.linear_mpc import prediction_matrices

DT = 0.1
A = np.array([[1.0, DT], [0.0, 1.0]])  # position, velocity
B = np.array([[0.5 * DT**2], [DT]])  # acceleration input
Q = np.diag([1.0, 0.1])
R = np.array([[0.05]])
N = 30


@pytest.fixture(scope="module")
def lqr():
    K, P = DiscreteTimeLinearQuadraticRegulator(A, B, Q, R)
    return np.asarray(K), np.asarray(P)


def _mpc(P, u_bound=100.0, solver="clarabel", **kw):
    return CondensedLinearMpc(A, B, Q, R, P, N, [-u_bound], [u_bound], solver=solver, **kw)


def _cost(z0, U, P):
    """The MPC's objective for the input plan U from z0 (zero reference)."""
    z, J = np.asarray(z0, float), 0.0
    for k, u in enumerate(U):
        z = A @ z + B @ u
        J += float(u @ R @ u) + float(z @ (P if k == len(U) - 1 else Q) @ z)
    return J


def test_prediction_matrices_roll_the_model_forward():
    Phi, Gamma = prediction_matrices(A, B, 4)
    z0, U = np.array([0.3, -1.0]), np.array([[0.5], [-0.2], [1.0], [0.0]])
    z, rows = z0, []
    for u in U:
        z = A @ z + B @ u
        rows.append(z)
    assert np.allclose(Phi @ z0 + Gamma @ U.ravel(), np.concatenate(rows))


@pytest.mark.parametrize("solver", ["clarabel", "osqp"])
def test_unconstrained_mpc_is_the_lqr(lqr, solver):
    K, P = lqr
    mpc = _mpc(P, solver=solver)
    tol = 1e-5 if solver == "clarabel" else 2e-3  # OSQP stops at eps 1e-4
    for z0 in ([1.0, 0.0], [-0.4, 0.8], [0.0, -2.0]):
        sol = mpc.solve(z0, np.zeros((N, 2)))
        assert sol.success and sol.slack == pytest.approx(0.0, abs=1e-6)
        assert np.allclose(sol.u[0], -K @ z0, atol=tol), (z0, sol.u[0], -K @ z0)
        z = np.asarray(z0, float)
        for k in range(N):  # the whole plan is the LQR's closed loop, and the predictions follow the model
            assert np.allclose(sol.u[k], -K @ z, atol=tol), k
            z = A @ z + B @ sol.u[k]
            assert np.allclose(sol.z[k], z, atol=1e-9)


def test_a_binding_input_bound_is_held_and_beats_the_clipped_lqr(lqr):
    K, P = lqr
    z0, bound = np.array([2.0, 0.0]), 0.5
    assert abs((-K @ z0)[0]) > 3 * bound, "the LQR would ask for more than the bound"
    sol = _mpc(P, bound).solve(z0, np.zeros((N, 2)))
    assert sol.success
    assert np.all(np.abs(sol.u) <= bound + 1e-6)
    assert sol.u[0, 0] == pytest.approx(-bound, abs=1e-6), "the bound binds at the first step"
    clipped, z = [], z0
    for _ in range(N):
        u = np.clip(-K @ z, -bound, bound)
        clipped.append(u)
        z = A @ z + B @ u
    assert _cost(z0, sol.u, P) < _cost(z0, np.array(clipped), P) - 1e-3
    osqp = _mpc(P, bound, solver="osqp").solve(z0, np.zeros((N, 2)))
    # OSQP (eps 1e-4) reaches the same optimum; its plan may switch a step apart, its cost may not
    assert osqp.success and np.all(np.abs(osqp.u) <= bound * (1 + 1e-4))
    assert _cost(z0, osqp.u, P) == pytest.approx(_cost(z0, sol.u, P), rel=1e-3)


def test_a_soft_state_bound_caps_the_speed(lqr):
    K, P = lqr
    z0 = np.array([3.0, 0.0])
    free = _mpc(P).solve(z0, np.zeros((N, 2)))
    assert np.max(np.abs(free.z[:, 1])) > 1.0, "unbounded, the plan moves faster than 1 m/s"
    capped = _mpc(P, state_bounds={1: (-0.6, 0.6)}).solve(z0, np.zeros((N, 2)))
    assert capped.success and np.max(np.abs(capped.z[:, 1])) <= 0.6 + capped.slack + 1e-6
    assert capped.slack < 1e-3, "a feasible bound needs no slack"


def test_move_blocking_holds_inputs_and_update_model_follows_a_new_plant(lqr):
    K, P = lqr
    blocks = [1, 2, 3, 4, 20]
    sol = _mpc(P, blocks=blocks).solve([1.0, 0.0], np.zeros((N, 2)))
    k = 0
    for b in blocks:
        assert np.allclose(sol.u[k:k + b], sol.u[k]), b
        k += b
    B2 = 2.0 * B
    K2, P2 = (np.asarray(m) for m in DiscreteTimeLinearQuadraticRegulator(A, B2, Q, R))
    mpc = _mpc(P)
    mpc.update_model(A, B2, Q, R, P2)
    z0 = np.array([0.7, -0.3])
    assert np.allclose(mpc.solve(z0, np.zeros((N, 2))).u[0], -K2 @ z0, atol=1e-5)


def test_bad_horizon_blocks_and_solver_are_refused(lqr):
    P = lqr[1]
    with pytest.raises(ValueError, match="horizon N = 0"):
        CondensedLinearMpc(A, B, Q, R, P, 0, [-1], [1])
    with pytest.raises(ValueError, match=r"blocks = \[1, 2\] must be positive and add up to N = 30"):
        _mpc(P, blocks=[1, 2])
    with pytest.raises(ValueError, match="solver = 'gurobi'"):
        _mpc(P, solver="gurobi")

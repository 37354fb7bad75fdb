"""Value-function bounds for point-based POMDP solvers (used by :mod:`ubot.belief.hsvi`).

* :class:`UpperBound`: ``V(b) <= min(max_a f_a . b,  min_i c . b + phi_i(b) (v_i - c . b_i))``,
  the fast informed bound's vectors ``f_a`` (Hauskrecht 2000) and the sawtooth over stored
  belief/value points (b_i, v_i) with the FIB's corners ``c_s = max_a f_a(s)`` as its base,
  ``phi_i(b) = min_{s: b_i(s) > 0} b(s) / b_i(s)`` (Smith & Simmons 2005).  Each is an upper
  bound, so their minimum is.
* :class:`LowerBound`: alpha-vectors ``V(b) >= max_k alpha_k . b``, each the value of a
  conditional plan, with the first action of that plan.

Both grow in place (capacity doubling) since a solver adds one point or vector per backup.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from .hsvi_trial import _upper_value
from .pbvi import AlphaVectors, _dominators
from .pomdp import POMDP, back, clock_named

__all__ = ["UpperBound", "LowerBound", "fast_informed_bound", "blind_policy_vectors", "qmdp_bound"]


def qmdp_bound(p: POMDP, tol: float = 1e-6, max_iter: int = 100_000, deadline: float | None = None,
               now=time.perf_counter) -> np.ndarray:
    """``Q(a, s)`` of the underlying MDP (QMDP): ``R + gamma T_a max_a' Q(a', .)``, iterated
    from ``max R / (1 - gamma)`` with sparse products on a sparse problem.  Every iterate
    bounds the optimum from above (the iteration decreases from an upper bound), so it may
    stop at ``deadline`` (on the clock ``now``) before ``tol``."""
    Q = np.full((p.n_actions, p.n_states), p.R.max() / (1 - p.discount))
    for _ in range(max_iter):
        v = Q.max(axis=0)
        new = p.R + p.discount * back(p, np.broadcast_to(v, Q.shape)[None])[0]
        done = np.max(np.abs(new - Q)) < tol
        Q = new
        if done or (deadline is not None and now() > deadline):
            break
    return Q


def _fib_operator(p: POMDP):
    """``M`` with ``(M Q^T)[(a, z, s), a'] = sum_s' T(s, a, s') O(a, s', z) Q(a', s')``: an
    (A Z S) x S matrix, sparse unless mostly nonzero; on a sparse problem it is built from
    the nonzeros, so no dense A x S x S x Z array is ever formed there."""
    from scipy import sparse

    A, S, Z = p.n_actions, p.n_states, p.n_observations
    if not p.sparse and A * Z * S * S <= 4_000_000:
        M = np.einsum("ast,atz->azst", p.T, p.O).reshape(A * Z * S, S)
        # even Hallway's is 92% zeros: a sparse product is then ~60x faster
        return sparse.csr_matrix(M) if M.size > 10_000 and np.count_nonzero(M) < 0.25 * M.size else M

    blocks = [p.T_csr[a].multiply(p.O[a, :, z][None, :]).tocsr() for a in range(A) for z in range(Z)]
    return sparse.vstack(blocks, format="csr")


def fast_informed_bound(p: POMDP, tol: float = 1e-6, max_iter: int = 10_000, time_budget: float | None = None,
                        clock: str = "wall") -> np.ndarray:
    """``Q(a, s)`` of the FIB (Hauskrecht 2000): ``R + gamma sum_z max_a' sum_s' T O Q(a', s')``;
    ``max_a Q[a] . b`` bounds ``V(b)`` from above.

    Iterated from the QMDP bound, which the FIB operator only lowers (it takes the max over
    a' per observation, QMDP per state), so every iterate is an upper bound at least as
    tight as QMDP: with ``time_budget`` [s] on ``clock`` ("wall" or "process") the
    iteration (QMDP's included) stops when it is spent, before ``tol`` if need be.  The
    products are sparse on a sparse problem (:func:`_fib_operator`)."""
    now = clock_named(clock, "fast_informed_bound")
    deadline = None if time_budget is None else now() + time_budget
    A, S, Z = p.n_actions, p.n_states, p.n_observations
    Q = qmdp_bound(p, tol, deadline=deadline, now=now)
    M = _fib_operator(p)
    for _ in range(max_iter):
        if deadline is not None and now() > deadline:
            break
        inner = np.asarray(M @ Q.T).reshape(A, Z, S, A).max(axis=3).sum(axis=1)
        new = np.minimum(p.R + p.discount * inner, Q)  # the min: round-off never loosens it
        if np.max(np.abs(new - Q)) < tol:
            return new
        Q = new
    return Q


def blind_policy_vectors(p: POMDP) -> AlphaVectors:
    """``alpha_a = (I - gamma T_a)^-1 R_a``: the value of always doing a (a lower bound);
    sparse LU solves on a sparse problem."""
    S = p.n_states
    if p.sparse:
        from scipy import sparse
        from scipy.sparse.linalg import spsolve

        eye = sparse.identity(S, format="csc")
        V = np.array([spsolve((eye - p.discount * p.T_csr[a]).tocsc(), p.R[a]) for a in range(p.n_actions)])
    else:
        V = np.array([np.linalg.solve(np.eye(S) - p.discount * p.T[a], p.R[a]) for a in range(p.n_actions)])
    return AlphaVectors(V, np.arange(p.n_actions))


@njit(cache=True)
def _upper_bound(B, fib, corner, idx, val, drop, order):
    """``min(max_a fib_a . b, c . b + min_i phi_i drop_i)`` per row b of B, with
    ``phi_i = min_{s in supp b_i} b(s) / b_i(s)`` and ``drop_i = v_i - c . b_i`` (``idx``/``val``:
    each point's support, padded with an index past the last state).

    A point can lower the bound by at most its ``drop_i`` (phi <= 1), and scanning its
    support only shrinks phi, so points that cannot beat the best so far are skipped or
    left early; ``order`` lists the points by increasing ``drop`` (the most promising first),
    so once ``drop`` reaches the best correction so far the scan ends.  Each support is
    stored by decreasing ``b_i(s)``, where the ratio is most likely to be small.  The FIB's
    value is the first "best so far", so only points that beat it are scanned to the end."""
    out = np.empty(B.shape[0])
    for r in range(B.shape[0]):  # per row the compiled trials' own kernel
        out[r] = _upper_value(B[r], fib, corner, idx, val, drop, order, order.shape[0])
    return out


class UpperBound:
    """The FIB's vectors and sawtooth points; see the module docstring."""

    def __init__(self, fib: np.ndarray, fib_vectors: bool = True):
        self.fib = np.ascontiguousarray(fib, dtype=float)  # (A, S)
        self.corner = self.fib.max(axis=0)  # (S,)
        if not fib_vectors:  # the classic HSVI bound: the sawtooth on the corners alone
            self.fib = self.corner[None, :].copy()
        S = self.fib.shape[1]
        self._n = 0
        self._b = np.zeros((16, S))
        self._v = np.zeros(16)
        self._drop = np.zeros(16)
        self._idx = np.full((16, 1), S, dtype=np.int64)
        self._val = np.ones((16, 1))
        self._order = np.zeros(16, dtype=np.int64)  # [:n]: the points by increasing drop

    def __len__(self) -> int:
        return self._n

    @property
    def points(self) -> np.ndarray:
        return self._b[:self._n]

    @property
    def point_values(self) -> np.ndarray:
        return self._v[:self._n]

    def fib_values(self, B: np.ndarray) -> np.ndarray:
        return np.max(np.atleast_2d(B) @ self.fib.T, axis=1)

    def values(self, B: np.ndarray, order: np.ndarray | None = None) -> np.ndarray:
        """The bound at each row of B (``order``: the points to use, by increasing drop)."""
        B = np.ascontiguousarray(np.atleast_2d(B), dtype=float)
        order = self._order[:self._n] if order is None else order
        return _upper_bound(B, self.fib, self.corner, self._idx, self._val, self._drop, order)

    def value(self, b: np.ndarray) -> float:
        return float(self.values(b[None, :])[0])

    def add(self, b: np.ndarray, v: float) -> None:
        """Store the point (b, v): ``v`` must bound ``V(b)`` from above."""
        S = len(self.corner)
        if self._n == len(self._b):
            self._grow(2 * len(self._b), self._idx.shape[1])
        nz = np.nonzero(b > 0)[0]
        nz = nz[np.argsort(-b[nz], kind="stable")]
        if len(nz) > self._idx.shape[1]:
            self._grow(len(self._b), len(nz))
        i = self._n
        self._b[i], self._v[i] = b, v
        self._drop[i] = v - b @ self.corner
        self._idx[i], self._val[i] = S, 1.0
        self._idx[i, :len(nz)], self._val[i, :len(nz)] = nz, b[nz]
        order = self._order[:i]
        pos = int(np.searchsorted(self._drop[order], self._drop[i], side="right"))
        self._order[pos + 1:i + 1] = order[pos:].copy()
        self._order[pos] = i
        self._n += 1

    def lower_corners(self, states: np.ndarray, values: np.ndarray) -> int:
        """Lower the corner values ``c_s`` at ``states`` to ``values`` where that is lower
        (each must bound ``V(e_s)`` from above); every stored point's drop is recomputed.
        Returns how many corners went down."""
        lower = values < self.corner[states] - 1e-12
        if not lower.any():
            return 0
        self.corner[states[lower]] = values[lower]
        n = self._n
        self._drop[:n] = self._v[:n] - self._b[:n] @ self.corner
        self._order[:n] = np.argsort(self._drop[:n], kind="stable")
        return int(lower.sum())

    def arrays(self) -> tuple:
        """The arrays a compiled search reads and fills in place (:mod:`ubot.belief.hsvi_trial`):
        FIB vectors, corners, points, values, drops, supports (indices, values), order."""
        return self.fib, self.corner, self._b, self._v, self._drop, self._idx, self._val, self._order

    def reserve(self, rows: int, width: int = 1) -> None:
        """Room for at least ``rows`` points and supports of ``width`` states (a compiled
        search adds points in place: :mod:`ubot.belief.hsvi_trial`)."""
        if rows > len(self._b) or width > self._idx.shape[1]:
            self._grow(max(rows, len(self._b)), max(width, self._idx.shape[1]))

    def _grow(self, rows: int, width: int) -> None:
        S = len(self.corner)
        n = self._n
        b, v, d = np.zeros((rows, S)), np.zeros(rows), np.zeros(rows)
        idx, val = np.full((rows, width), S, dtype=np.int64), np.ones((rows, width))
        order = np.zeros(rows, dtype=np.int64)
        b[:n], v[:n], d[:n], order[:n] = self._b[:n], self._v[:n], self._drop[:n], self._order[:n]
        w = self._idx.shape[1]
        idx[:n, :w], val[:n, :w] = self._idx[:n], self._val[:n]
        self._b, self._v, self._drop, self._idx, self._val, self._order = b, v, d, idx, val, order

    def prune(self) -> int:
        """Drop points the others already bound at least as tightly; returns how many."""
        n = self._n
        keep = np.ones(n, bool)
        full = self._order[:n].copy()
        for i in np.argsort(-self._drop[:n]):  # the weakest points first
            keep[i] = False
            others = full[keep[full]]
            if len(others) == 0 or self.values(self._b[i][None, :], others)[0] > self._v[i] + 1e-12:
                keep[i] = True
        dropped = int(n - keep.sum())
        if dropped:
            k = np.nonzero(keep)[0]
            m = len(k)
            self._b[:m], self._v[:m], self._drop[:m] = self._b[k], self._v[k], self._drop[k]
            self._idx[:m], self._val[:m] = self._idx[k], self._val[k]
            self._n = m
            self._order[:m] = np.argsort(self._drop[:m], kind="stable")
        return dropped


@njit(cache=True)
def _reach(ids, kids, live, marks, rep_from, rep_to):
    """Mark (in ``marks``, in place) every row reached from the marked ones through
    ``kids`` (ids; -1 none), where an id not among the ``live`` rows stands for its
    replacement (``rep_from`` sorted -> ``rep_to``), followed until a live row or none."""
    order = np.argsort(ids)
    sorted_ids = ids[order]
    stack = list(np.flatnonzero(marks))
    while len(stack):
        i = stack.pop()
        for z in range(kids.shape[1]):
            c = kids[i, z]
            row = -1
            while c >= 0:
                pos = np.searchsorted(sorted_ids, c)
                if pos < len(sorted_ids) and sorted_ids[pos] == c and live[order[pos]]:
                    row = order[pos]
                    break
                pos = np.searchsorted(rep_from, c)
                c = rep_to[pos] if pos < len(rep_from) and rep_from[pos] == c else -1
            if row >= 0 and not marks[row]:
                marks[row] = True
                stack.append(row)


class LowerBound:
    """Alpha-vectors with their actions, grown in place; kept both as rows and as columns
    (``_VT``, S x capacity), so a product with a belief of small support reads only the
    support's rows of ``_VT``.

    Each vector has an id and, if it came from a backup, the ids of the vectors its plan
    continues with after each observation (``_kids``, -1 for a vector given whole: blind
    policies, seeds).  :meth:`prune` keeps those children (or a vector that dominates
    them) as long as their parent stays: then every vector is at most
    ``R_a + gamma T_a sum_z O_a,z (.) max_k alpha_k`` at every belief, so the policy greedy
    in the vectors earns at least their value (it is the plan or better).  Pruning by
    witnesses alone breaks that: on RockSample(5, 5) the greedy policy of 20 HSVI trials'
    vectors earned 18.8 +- 0.6 against a claimed 21.4 (measured), as the children of the
    vector best at b0 had gone.  Kept in the active set, those children slowed every
    backup (ARcube ORIENT: the median time to 1% 0.82 s instead of 0.57 s), so they go to an
    archive that the search does not read and the executed policy does (:attr:`policy`)."""

    def __init__(self, V: AlphaVectors, n_observations: int = 1):
        V = V.pruned()
        self._n = len(V.vectors)
        cap = max(16, 2 * self._n)
        self._V = np.zeros((cap, V.vectors.shape[1]))
        self._VT = np.zeros((V.vectors.shape[1], cap))
        self._a = np.zeros(cap, dtype=np.int64)
        self._id = np.zeros(cap, dtype=np.int64)
        self._kids = np.full((cap, n_observations), -1, dtype=np.int64)
        self._V[:self._n], self._a[:self._n] = V.vectors, V.actions
        self._VT[:, :self._n] = V.vectors.T
        self._id[:self._n] = np.arange(self._n)
        self._next = np.array([self._n], dtype=np.int64)  # the next id (an array: the compiled trial adds too)
        # ids of vectors pruned as dominated -> ids of their dominators
        self._rep_from, self._rep_to = np.zeros(0, np.int64), np.zeros(0, np.int64)
        S, Z = self._V.shape[1], n_observations
        # vectors no witness needs but a kept vector's plan continues with: rows, actions, ids, kids
        self._archive = (np.zeros((0, S)), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, Z), np.int64))
        self._fixed = AlphaVectors(np.zeros((0, S)), np.zeros(0, np.int64))

    def __len__(self) -> int:
        return self._n

    @property
    def vectors(self) -> AlphaVectors:
        return AlphaVectors(self._V[:self._n], self._a[:self._n])

    @property
    def matrix(self) -> np.ndarray:
        """The vectors as rows (a view)."""
        return self._V[:self._n]

    @property
    def ids(self) -> np.ndarray:
        return self._id[:self._n]

    def columns(self, cols: np.ndarray) -> np.ndarray:
        """The vectors' entries at the states ``cols``, as a len(cols) x k array."""
        return self._VT[cols, :self._n]

    def values(self, B: np.ndarray) -> np.ndarray:
        """``max_k alpha_k . b`` per row b of B, over B's support only when it is small."""
        B = np.atleast_2d(B)
        if B.shape[1] >= 200:
            cols = np.flatnonzero(B.any(axis=0))
            if 2 * len(cols) < B.shape[1]:
                return np.max(B[:, cols] @ self._VT[cols, :self._n], axis=1)
        return np.max(B @ self._V[:self._n].T, axis=1)

    def value(self, b: np.ndarray) -> float:
        if len(b) < 200:
            return float(np.max(self._V[:self._n] @ b))
        return float(self.values(b[None, :])[0])

    def arrays(self) -> tuple:
        """The arrays a compiled search reads and fills in place (:mod:`ubot.belief.hsvi_trial`):
        rows, columns, actions, ids, children's ids, the next id."""
        return self._V, self._VT, self._a, self._id, self._kids, self._next

    def reserve(self, rows: int) -> None:
        """Room for at least ``rows`` vectors (a compiled search adds them in place)."""
        if rows > len(self._V):
            self._resize(max(rows, 2 * len(self._V)))

    def _resize(self, cap: int) -> None:
        n, S = self._n, self._V.shape[1]
        V, VT, a = np.zeros((cap, S)), np.zeros((S, cap)), np.zeros(cap, dtype=np.int64)
        ids, kids = np.zeros(cap, dtype=np.int64), np.full((cap, self._kids.shape[1]), -1, dtype=np.int64)
        V[:n], VT[:, :n], a[:n] = self._V[:n], self._VT[:, :n], self._a[:n]
        ids[:n], kids[:n] = self._id[:n], self._kids[:n]
        self._V, self._VT, self._a, self._id, self._kids = V, VT, a, ids, kids

    def add(self, alpha: np.ndarray, action: int, kids: np.ndarray | None = None) -> None:
        """Add a vector; ``kids``: the ids of the vectors its plan continues with, one per
        observation (None: a vector given whole)."""
        if self._n == len(self._V):
            self._resize(2 * self._n)
        i = self._n
        self._V[i], self._VT[:, i], self._a[i] = alpha, alpha, action
        self._id[i] = self._next[0]
        self._next[0] += 1
        self._kids[i] = -1 if kids is None else kids
        self._n += 1

    def prune(self, witnesses: np.ndarray | None = None) -> int:
        """Drop pointwise-dominated vectors and, given ``witnesses`` (beliefs, n x S), vectors
        that are best at none of them (as SARSOP does: the bound stays valid, and only the
        vectors that matter where the search has been are kept); the children of the vectors
        kept (see the class docstring) go to the archive instead, which only the executed
        policy (:attr:`policy`) reads.  Returns how many left the active set."""
        n = self._n
        V = self._V[:n]
        by = _dominators(np.ascontiguousarray(V))
        keep = by < 0
        gone = np.flatnonzero(~keep)
        self._rep_from = np.concatenate([self._rep_from, self._id[gone]])
        self._rep_to = np.concatenate([self._rep_to, self._id[by[gone]]])
        if witnesses is not None and len(witnesses):
            chosen = np.zeros(n, bool)
            chosen[np.unique(np.argmax(witnesses @ V.T, axis=1))] = True
            chosen &= keep
            self._protect(chosen, keep)
            keep = chosen
        k = np.nonzero(keep)[0]
        m = len(k)
        self._V[:m], self._a[:m], self._id[:m], self._kids[:m] = V[k], self._a[k], self._id[k], self._kids[k]
        self._VT[:, :m] = self._V[:m].T
        self._n = m
        return n - m

    def _protect(self, chosen: np.ndarray, present: np.ndarray) -> None:
        """Rebuild the archive: the vectors (active and ``present`` but not ``chosen``, or
        archived) reached from the chosen ones through children, a dominated child standing
        for its dominator."""
        n, arch = self._n, self._archive
        ids = np.concatenate([self._id[:n], arch[2]])
        kids = np.vstack([self._kids[:n], arch[3]])
        live = np.concatenate([present, np.ones(len(arch[2]), bool)])
        marks = np.concatenate([chosen, np.zeros(len(arch[2]), bool)])
        order = np.argsort(self._rep_from, kind="stable")
        _reach(ids, kids, live, marks, self._rep_from[order], self._rep_to[order])
        moved = np.flatnonzero(marks[:n] & ~chosen)
        kept = np.flatnonzero(marks[n:])
        self._archive = (np.vstack([self._V[moved], arch[0][kept]]), np.concatenate([self._a[moved], arch[1][kept]]),
                         np.concatenate([self._id[moved], arch[2][kept]]),
                         np.vstack([self._kids[moved], arch[3][kept]]))

    def keep_for_policy(self, V: AlphaVectors) -> None:
        """Vectors the policy keeps whatever the pruning (e.g. a seed's whole PBVI union,
        whose last generation's children are in it)."""
        self._fixed = AlphaVectors(np.vstack([self._fixed.vectors, V.vectors]),
                                   np.concatenate([self._fixed.actions, V.actions]))

    @property
    def policy(self) -> AlphaVectors:
        """The active vectors, the archive and those kept for the policy: the policy greedy
        in them earns at least their value (the class docstring), which is the active
        vectors' at every witness."""
        V = [self._V[:self._n], self._archive[0], self._fixed.vectors]
        if len(V[0]) == self._n and not len(V[1]) and not len(V[2]):
            return self.vectors
        return AlphaVectors(np.vstack(V), np.concatenate([self._a[:self._n], self._archive[1], self._fixed.actions]))

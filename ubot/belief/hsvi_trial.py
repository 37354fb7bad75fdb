"""One HSVI trial compiled (numba), for problems with dense arrays (``not POMDP.sparse``).

The same search as :meth:`ubot.belief.hsvi.HSVI._explore` (its docstring and the module's
give the rules: the action greedy in the upper bound, the observation with the largest
weighted excess gap, SARSOP's targets handed down, both bounds backed up on the way
back, with the point-based backup of Eq. 4.19-4.22, Sec. 4.4), written as loops over the
bounds' arrays instead of numpy calls (the backup's scores of every vector at every
successor stay one BLAS product).  On small problems the numpy calls' overhead was the
cost: Tiger (2 states) spent ~330 us per belief backed up, nearly all of it in the
interpreter, and needed ~2,800 of them to close to 1% (HSVI's fixed ``eps``).  Each
vector added records its children's ids (:class:`ubot.belief.bounds.LowerBound`).

The trial descends from ``b0`` storing each belief's action, observation, p(z | b, a) and
the upper bounds on Q(b, .) and at its posteriors; then, from the deepest belief up, it
re-evaluates the explored child's upper bound, recomputes the successors (cheaper than
keeping A x Z x S per level) and backs both bounds up, as the recursion does on its way
back.  The bounds' arrays must have room for one more vector and one more point per level
(the caller grows them); the clock is read by the caller between trials.
"""

from __future__ import annotations

import numpy as np
from numba import njit

LIVE = 1e-12  # p(z | b, a) above which an observation counts (as in hsvi.py)


@njit(cache=True)
def _successors(b, T, O_azt, pz, post):
    """p(z | b, a) into ``pz`` (A, Z) and the unnormalised ``b T_a (.) O_a,z`` into ``post``
    (A, Z, S) (:func:`_normalise` makes them the posteriors)."""
    A, Z, S = O_azt.shape
    pred = np.zeros(S)
    for a in range(A):
        pred[:] = 0.0
        for s in range(S):
            w = b[s]
            if w != 0.0:
                for s2 in range(S):
                    pred[s2] += w * T[a, s, s2]
        for z in range(Z):
            tot = 0.0
            for s2 in range(S):
                v = pred[s2] * O_azt[a, z, s2]
                post[a, z, s2] = v
                tot += v
            pz[a, z] = tot


@njit(cache=True)
def _normalise(pz, joint, post):
    A, Z, S = joint.shape
    for a in range(A):
        for z in range(Z):
            p = pz[a, z]
            if p > 0.0:
                for s in range(S):
                    post[a, z, s] = joint[a, z, s] / p
            else:
                for s in range(S):
                    post[a, z, s] = 0.0


@njit(cache=True)
def _lower_value(b, VT, n):
    """``max_k V[k] . b`` over b's support, along the rows of ``VT`` (V transposed)."""
    acc = np.zeros(n)
    for s in range(b.shape[0]):
        w = b[s]
        if w != 0.0:
            row = VT[s]
            for k in range(n):
                acc[k] += w * row[k]
    return np.max(acc) if n else -np.inf


@njit(cache=True)
def _fib_value(b, fib):
    f = -np.inf
    for a in range(fib.shape[0]):
        v = 0.0
        for s in range(b.shape[0]):
            v += b[s] * fib[a, s]
        if v > f:
            f = v
    return f


@njit(cache=True)
def _upper_value(b, fib, corner, idx, val, drop, order, m):
    """The bound of :func:`ubot.belief.bounds._upper_bound` at one belief (``order[:m]``)."""
    S = b.shape[0]
    cb = 0.0
    for s in range(S):
        cb += b[s] * corner[s]
    best = min(_fib_value(b, fib) - cb, 0.0)
    for k in range(m):
        i = order[k]
        d = drop[i]
        if d >= best:
            break
        phi = 1.0
        for j in range(idx.shape[1]):
            s = idx[i, j]
            if s >= S:
                break
            ratio = b[s] / val[i, j]
            if ratio < phi:
                phi = ratio
                if phi * d >= best:
                    break
        if phi * d < best:
            best = phi * d
    return cb + best


@njit(cache=True)
def _q(a, b, R, gamma, pz, ub):
    v = 0.0
    for s in range(b.shape[0]):
        v += R[a, s] * b[s]
    f = 0.0
    for z in range(pz.shape[1]):
        if pz[a, z] > LIVE:
            f += pz[a, z] * ub[a, z]
    return v + gamma * f


@njit(cache=True)
def _upper_q(b, pz, post, R, gamma, min_prob, fib, corner, idx, val, drop, order, m, q, ub):
    """Upper bounds on Q(b, .) into ``q`` and at the posteriors into ``ub``, lazily (as
    :meth:`ubot.belief.hsvi.HSVI._upper_q`): the FIB everywhere, then the full bound at the
    likely posteriors of the actions, best first, while one can still beat the best."""
    A, Z = pz.shape
    for a in range(A):
        for z in range(Z):
            ub[a, z] = _fib_value(post[a, z], fib) if pz[a, z] > LIVE else 0.0
        q[a] = _q(a, b, R, gamma, pz, ub)
    best = -np.inf
    for a in np.argsort(-q):
        if q[a] <= best:
            break
        refined = False
        for z in range(Z):
            if pz[a, z] >= min_prob:
                ub[a, z] = _upper_value(post[a, z], fib, corner, idx, val, drop, order, m)
                refined = True
        if refined:
            q[a] = _q(a, b, R, gamma, pz, ub)
        if q[a] > best:
            best = q[a]


@njit(cache=True)
def _lower_backup(b, pz, joint, T, O_azt, R, gamma, V, n, alpha_out, kids_out):
    """Eq. 4.19-4.22 at b from its unnormalised successors ``joint`` (as
    :meth:`ubot.belief.hsvi.HSVI._lower_backup`; an impossible observation takes the first
    vector, as an argmax over zeros does): the vector into ``alpha_out``, the rows of the
    vectors it continues with into ``kids_out`` (Z,); returns its action.  The scores of
    every vector at every successor are one matrix product (BLAS: 2.4x the loops' speed on
    the ARcube ORIENT task, 231 successors x 50 states x ~180 vectors)."""
    A, Z, S = O_azt.shape
    scores = np.dot(joint.reshape(A * Z, S), V[:n].T)
    W = np.zeros((A, S))
    kb = np.zeros((A, Z), np.int64)
    for a in range(A):
        for z in range(Z):
            k = 0
            if pz[a, z] > 0.0:
                k = int(np.argmax(scores[a * Z + z]))
            kb[a, z] = k
            for s in range(S):
                W[a, s] += O_azt[a, z, s] * V[k, s]
    best_v, best_a = -np.inf, 0
    for a in range(A):
        alpha = R[a] + gamma * np.dot(T[a], W[a])
        v = np.dot(alpha, b)
        if v > best_v:
            best_v, best_a = v, a
            alpha_out[:] = alpha
            kids_out[:] = kb[a]
    return best_a


@njit(cache=True)
def _add_upper(b, v, corner, P, Pv, drop, idx, val, order, n):
    """Store the point (b, v) at index n (room is the caller's): its support by decreasing
    b(s), and its place in ``order`` (by increasing drop)."""
    S = b.shape[0]
    P[n, :] = b
    Pv[n] = v
    d = v
    for s in range(S):
        d -= b[s] * corner[s]
    drop[n] = d
    supp = np.argsort(-b, kind="mergesort")
    w = 0
    for j in range(S):
        s = supp[j]
        if b[s] > 0.0:
            idx[n, w] = s
            val[n, w] = b[s]
            w += 1
    for j in range(w, idx.shape[1]):
        idx[n, j] = S
        val[n, j] = 1.0
    # insert after the points of equal drop (np.searchsorted side="right")
    pos = n
    while pos > 0 and drop[order[pos - 1]] > d:
        order[pos] = order[pos - 1]
        pos -= 1
    order[pos] = n


@njit(cache=True)
def _add_lower(alpha, a, kid_rows, V, VT, Va, Vid, Vkids, next_id, nV):
    """Append a vector with its action, a fresh id and its children's ids."""
    k = nV[0]
    V[k, :] = alpha
    VT[:, k] = alpha
    Va[k] = a
    Vid[k] = next_id[0]
    next_id[0] += 1
    for z in range(kid_rows.shape[0]):
        Vkids[k, z] = Vid[kid_rows[z]]
    nV[0] = k + 1


@njit(cache=True)
def _update(b, T, O_azt, R, gamma, pz, joint, q, V, VT, Va, Vid, Vkids, next_id, nV, fib, corner, P, Pv, drop,
            idx, val, order, nP, alpha):
    """Back both bounds up at b (``q``: upper bounds on Q(b, .)); the counts are 1-arrays."""
    _successors(b, T, O_azt, pz, joint)
    kid_rows = np.zeros(O_azt.shape[1], np.int64)
    a = _lower_backup(b, pz, joint, T, O_azt, R, gamma, V, nV[0], alpha, kid_rows)
    lv = 0.0
    for s in range(b.shape[0]):
        lv += alpha[s] * b[s]
    if lv > _lower_value(b, VT, nV[0]) + 1e-12:
        _add_lower(alpha, a, kid_rows, V, VT, Va, Vid, Vkids, next_id, nV)
    v = np.max(q)
    if v < _upper_value(b, fib, corner, idx, val, drop, order, nP[0]) - 1e-12:
        _add_upper(b, v, corner, P, Pv, drop, idx, val, order, nP[0])
        nP[0] += 1


@njit(cache=True)
def trial(b0, eps, target0, max_depth, propagate, min_prob, T, O_azt, R, gamma,
          V, VT, Va, Vid, Vkids, next_id, nV, fib, corner, P, Pv, drop, idx, val, order, nP):
    """One trial from ``b0`` (``eps``: HSVI's gap at the root, ``target0``: the root's
    target); returns how many beliefs were backed up."""
    A, Z, S = O_azt.shape
    D = max_depth + 1
    Bs = np.zeros((D, S))
    PZ = np.zeros((D, A, Z))
    UB = np.zeros((D, A, Z))
    Q = np.zeros((D, A))
    acts = np.zeros(D, np.int64)
    obs = np.full(D, -1, np.int64)
    pz = np.zeros((A, Z))
    joint = np.zeros((A, Z, S))
    post = np.zeros((A, Z, S))
    alpha = np.zeros(S)
    Bs[0] = b0
    target, gap = target0, np.nan
    depth = -1  # the deepest belief to back up
    for t in range(max_depth):
        b = Bs[t]
        floor = eps * gamma ** (-t)
        if np.isnan(gap):
            gap = _upper_value(b, fib, corner, idx, val, drop, order, nP[0]) - _lower_value(b, VT, nV[0])
        if gap <= max(target, floor):
            break
        depth = t
        _successors(b, T, O_azt, pz, joint)
        _normalise(pz, joint, post)
        q, ub = Q[t], UB[t]
        _upper_q(b, pz, post, R, gamma, min_prob, fib, corner, idx, val, drop, order, nP[0], q, ub)
        a = int(np.argmax(q))
        rare = False
        for z in range(Z):
            if pz[a, z] > LIVE and pz[a, z] < min_prob:
                ub[a, z] = _upper_value(post[a, z], fib, corner, idx, val, drop, order, nP[0])
                rare = True
        if rare:
            q[a] = min(q[a], _q(a, b, R, gamma, pz, ub))
        z_best, e_best, mass = -1, -np.inf, 0.0
        gaps = np.zeros(Z)
        for z in range(Z):
            if pz[a, z] > LIVE:
                gaps[z] = ub[a, z] - _lower_value(post[a, z], VT, nV[0])
                mass += pz[a, z] * gaps[z]
                e = pz[a, z] * (gaps[z] - floor / gamma)
                if e > e_best:
                    e_best, z_best = e, z
        acts[t] = a
        PZ[t] = pz
        if z_best < 0:
            break
        obs[t] = z_best
        child = 0.0
        if propagate:
            rest = mass - pz[a, z_best] * gaps[z_best]
            child = (max(target, floor) / gamma - rest) / pz[a, z_best]
        Bs[t + 1] = post[a, z_best]
        target, gap = child, gaps[z_best]
    for t in range(depth, -1, -1):
        q, ub, a, z = Q[t], UB[t], acts[t], obs[t]
        if z >= 0:  # the child's subtree changed: its bound, and with it Q(b, a)
            ub[a, z] = _upper_value(Bs[t + 1], fib, corner, idx, val, drop, order, nP[0])
            q[a] = min(q[a], _q(a, Bs[t], R, gamma, PZ[t], ub))
        _update(Bs[t], T, O_azt, R, gamma, pz, joint, q, V, VT, Va, Vid, Vkids, next_id, nV, fib, corner, P, Pv,
                drop, idx, val, order, nP, alpha)
    return depth + 1


@njit(cache=True)
def corner_values(T, O_azt, R, gamma, min_prob, V, VT, Va, Vid, Vkids, next_id, nV, fib, corner, P, Pv, drop, idx,
                  val, order, nP):
    """Both bounds backed up at every corner ``e_s`` (as
    :meth:`ubot.belief.hsvi.HSVI._update_corners`): lower-bound vectors that improve
    ``V(e_s)`` are added (room for S more is the caller's); returns the backed-up upper
    values, for :meth:`ubot.belief.bounds.UpperBound.lower_corners`."""
    A, Z, S = O_azt.shape
    pz = np.zeros((A, Z))
    joint = np.zeros((A, Z, S))
    post = np.zeros((A, Z, S))
    q = np.zeros(A)
    ub = np.zeros((A, Z))
    alpha = np.zeros(S)
    kid_rows = np.zeros(Z, np.int64)
    values = np.empty(S)
    e = np.zeros(S)
    for s in range(S):
        e[:] = 0.0
        e[s] = 1.0
        _successors(e, T, O_azt, pz, joint)
        _normalise(pz, joint, post)
        _upper_q(e, pz, post, R, gamma, min_prob, fib, corner, idx, val, drop, order, nP[0], q, ub)
        values[s] = np.max(q)
        a = _lower_backup(e, pz, joint, T, O_azt, R, gamma, V, nV[0], alpha, kid_rows)
        if alpha[s] > _lower_value(e, VT, nV[0]) + 1e-12:
            _add_lower(alpha, a, kid_rows, V, VT, Va, Vid, Vkids, next_id, nV)
    return values

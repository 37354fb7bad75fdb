"""The lattice as arrays, shared by the search (:mod:`.astar`) and the heuristics (:mod:`.heuristic`).

:func:`pack_primitives` lays the motion primitives out by (posture, start heading);
:func:`reversed_primitives` indexes them by end heading for searches backwards from a goal;
:func:`heap_push` / :func:`heap_pop` are the compiled binary heap of the backward searches,
:func:`key_push` / :func:`key_pop` the one A* uses, on int64 keys that break ties in f
(:func:`queue_key`); :func:`heuristic_at` is A*'s heuristic, looked up state by state;
:func:`backward_costs` is the Dijkstra backwards from a goal square (the exact cost-to-go, and
the free-space heading table), :func:`corridor_costs` the one restricted to a corridor (the
corridor heuristic).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lattice import N_HEADINGS, PrimitiveSet

__all__ = ["pack_primitives", "reversed_primitives", "heap_push", "heap_pop", "queue_key", "key_push", "key_pop",
           "heuristic_at", "backward_costs", "corridor_costs", "TIE_BITS", "primitive_layers"]


def pack_primitives(ps: PrimitiveSet):
    order = sorted(range(len(ps.primitives)), key=lambda i: (ps.primitives[i].posture, ps.primitives[i].start_heading))
    prims = [ps.primitives[i] for i in order]
    offset = np.zeros(2 * N_HEADINGS + 1, dtype=np.int64)
    for p in prims:
        offset[p.posture * N_HEADINGS + p.start_heading + 1] += 1
    offset = np.cumsum(offset)
    dx = np.array([p.dx for p in prims], dtype=np.int64)
    dy = np.array([p.dy for p in prims], dtype=np.int64)
    dh = np.array([p.dheading for p in prims], dtype=np.int64)
    cost = np.array([p.cost for p in prims])
    cell_off = np.zeros(len(prims) + 1, dtype=np.int64)
    cell_off[1:] = np.cumsum([len(p.cells) for p in prims])
    cells = np.array([c for p in prims for c in p.cells], dtype=np.int64).reshape(-1, 2)
    return offset, dx, dy, dh, cost, cell_off, cells[:, 0].copy(), cells[:, 1].copy(), prims


def primitive_layers(prims) -> np.ndarray:
    """Per packed primitive, the layer of :meth:`~ubot.navigation.world.World.lattice_occupancy`
    its swept cells are checked in: 0 balancing; prone 1 straight (forward, backward), 2 a left
    arc, 3 a right arc (the arms steered into the turn)."""
    return np.array([0 if p.posture == 0 else 1 if p.dheading == 0 else 2 if p.dheading > 0 else 3 for p in prims],
                    dtype=np.int64)


@njit(cache=True)
def heap_push(heap_f, heap_s, size, f, s):
    if size >= len(heap_f):
        nf = np.empty(2 * len(heap_f))
        ns = np.empty(2 * len(heap_s), dtype=np.int64)
        nf[:size] = heap_f[:size]
        ns[:size] = heap_s[:size]
        heap_f, heap_s = nf, ns
    i = size
    heap_f[i] = f
    heap_s[i] = s
    while i > 0:
        parent = (i - 1) >> 1
        if heap_f[parent] <= heap_f[i]:
            break
        heap_f[parent], heap_f[i] = heap_f[i], heap_f[parent]
        heap_s[parent], heap_s[i] = heap_s[i], heap_s[parent]
        i = parent
    return heap_f, heap_s, size + 1


@njit(cache=True)
def heap_pop(heap_f, heap_s, size):
    f, s = heap_f[0], heap_s[0]
    size -= 1
    heap_f[0] = heap_f[size]
    heap_s[0] = heap_s[size]
    i = 0
    while True:
        l, r, m = 2 * i + 1, 2 * i + 2, i
        if l < size and heap_f[l] < heap_f[m]:
            m = l
        if r < size and heap_f[r] < heap_f[m]:
            m = r
        if m == i:
            break
        heap_f[m], heap_f[i] = heap_f[i], heap_f[m]
        heap_s[m], heap_s[i] = heap_s[i], heap_s[m]
        i = m
    return f, s, size


#: bits of an A* queue key below the rounded f: the tie-breaking rank
TIE_BITS = 24
_F_MAX = (1 << (62 - TIE_BITS)) - 1  # f beyond ~27,000 s all share the last rank


@njit(cache=True, inline="always")
def queue_key(f, g, tie):
    """One int64 A* queue key: f rounded to 1e-7 s (so that equal costs summed in different
    orders compare equal) in the high bits, and below it the rank among equal f: ``tie`` = 1
    the larger g first, -1 the smaller g first, 0 none (g in 1e-4 s, up to ~1,677 s)."""
    fq = np.int64(f * 1e7 + 0.5) if f < _F_MAX * 1e-7 else np.int64(_F_MAX)
    t = np.int64(0)
    if tie != 0:
        gq = np.int64(g * 1e4) if g < 1677.0 else np.int64((1 << TIE_BITS) - 1)
        t = (np.int64((1 << TIE_BITS) - 1) - gq) if tie > 0 else gq
    return (fq << TIE_BITS) | t


@njit(cache=True)
def key_push(heap_k, heap_s, size, k, s):
    """Push state ``s`` with the int64 key ``k`` (see :func:`queue_key`)."""
    if size >= len(heap_k):
        nk = np.empty(2 * len(heap_k), dtype=np.int64)
        ns = np.empty(2 * len(heap_s), dtype=np.int64)
        nk[:size] = heap_k[:size]
        ns[:size] = heap_s[:size]
        heap_k, heap_s = nk, ns
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if heap_k[parent] <= k:
            break
        heap_k[i], heap_s[i] = heap_k[parent], heap_s[parent]
        i = parent
    heap_k[i], heap_s[i] = k, s
    return heap_k, heap_s, size + 1


@njit(cache=True)
def key_pop(heap_k, heap_s, size):
    """Pop the state with the least key: (key, s, size)."""
    k, s = heap_k[0], heap_s[0]
    size -= 1
    lk, ls = heap_k[size], heap_s[size]
    i = 0
    while True:
        l = 2 * i + 1
        if l >= size:
            break
        m = l
        if l + 1 < size and heap_k[l + 1] < heap_k[l]:
            m = l + 1
        if heap_k[m] >= lk:
            break
        heap_k[i], heap_s[i] = heap_k[m], heap_s[m]
        i = m
    heap_k[i], heap_s[i] = lk, ls
    return k, s, size


@njit(cache=True, inline="always")
def bucket_push(head, nb, ent_s, ent_next, ne, s, b):
    """Put state ``s`` in Dial's bucket ``b`` (a linked list: ``head[b]`` -> ``ent_next``),
    growing the bucket heads and the entry arrays as needed; returns the (maybe new) arrays."""
    if b >= nb:
        grown = np.full(2 * b + 2, -1, dtype=np.int64)
        grown[:nb] = head
        head, nb = grown, 2 * b + 2
    if ne >= len(ent_s):
        ent_s = np.concatenate((ent_s, np.empty(len(ent_s), dtype=np.int64)))
        ent_next = np.concatenate((ent_next, np.empty(len(ent_next), dtype=np.int64)))
    ent_s[ne], ent_next[ne], head[b] = s, head[b], ne
    return head, nb, ent_s, ent_next, ne + 1


@njit(cache=True, inline="always")
def heuristic_at(htab, lut, lut_x0, lut_y0, cids, cvals, p, y, x, h):
    """The search's heuristic at state (p, y, x, h): the 2-D table ``htab[p, y, x]``, its max with
    the free-space table ``lut[p, y - lut_y0, x - lut_x0, h]`` inside that window, and with the
    corridor's ``cvals[cids[p, y, x] * 36 + h]`` on a corridor cell (``cids`` >= 0)."""
    v = htab[p, y, x]
    ly, lx = y - lut_y0, x - lut_x0
    if 0 <= ly < lut.shape[1] and 0 <= lx < lut.shape[2]:
        v = max(v, lut[p, ly, lx, h])
    if cids.shape[0] > 0:
        i = cids[p, y, x]
        if i >= 0:
            v = max(v, cvals[i * 36 + h])
    return v


def reversed_primitives(offset: np.ndarray, pdh: np.ndarray):
    """Packed primitives indexed by (posture, *end* heading), for searches backwards from a goal:
    (order, reverse offsets, start heading of each primitive)."""
    H = N_HEADINGS
    slot = np.repeat(np.arange(2 * H), np.diff(offset))  # posture * H + start heading, per primitive
    start_heading = slot % H
    end = (slot // H) * H + (start_heading + pdh) % H
    order = np.argsort(end, kind="stable")
    return order.astype(np.int64), np.searchsorted(end[order], np.arange(2 * H + 1)).astype(np.int64), \
        start_heading.astype(np.int64)


@njit(cache=True)
def backward_costs(occ, tocc, goal_x, goal_y, goal_p, goal_tol, order, roff, h0of, pdx, pdy, pcost, cell_off, cdx, cdy,
                    tcost, check_cells, play):
    """Dijkstra backwards from the goal square (free cells within ``goal_tol`` of the goal cell,
    posture ``goal_p``, any heading) over the lattice of ``occ`` (2, 36, ny, nx: posture, heading),
    both postures and the transitions where ``tocc`` (36, ny, nx) is free: (2, ny, nx, 36) exact
    costs-to-go.  A primitive's swept cells must be free in its layer ``play[j]`` of ``occ`` at its
    start and its end heading.  With ``check_cells`` false only a
    primitive's end points must lie in the grid (the free-space table's window)."""
    H = 36
    P, ny, nx = 2, occ.shape[2], occ.shape[3]
    n = P * ny * nx * H
    g = np.full(n, np.inf)
    closed = np.zeros(n, dtype=np.uint8)
    heap_f = np.empty(1 << 16)
    heap_s = np.empty(1 << 16, dtype=np.int64)
    size = 0
    for y in range(max(0, goal_y - goal_tol), min(ny, goal_y + goal_tol + 1)):
        for x in range(max(0, goal_x - goal_tol), min(nx, goal_x + goal_tol + 1)):
            for h in range(H):
                if occ[goal_p, h, y, x]:
                    continue
                s = ((goal_p * ny + y) * nx + x) * H + h
                g[s] = 0.0
                heap_f, heap_s, size = heap_push(heap_f, heap_s, size, 0.0, s)
    while size > 0:
        f, s, size = heap_pop(heap_f, heap_s, size)
        if closed[s]:
            continue
        closed[s] = 1
        h = s % H
        x = (s // H) % nx
        y = (s // (H * nx)) % ny
        p = s // (H * nx * ny)
        for k in range(roff[p * H + h], roff[p * H + h + 1]):  # primitives ending at this heading
            j = order[k]
            xs, ys = x - pdx[j], y - pdy[j]
            if xs < 0 or ys < 0 or xs >= nx or ys >= ny:
                continue
            ok = True
            h0 = h0of[j]
            if check_cells:
                for c in range(cell_off[j], cell_off[j + 1]):
                    cx, cy = xs + cdx[c], ys + cdy[c]
                    if cx < 0 or cy < 0 or cx >= nx or cy >= ny or occ[play[j], h0, cy, cx] or occ[play[j], h, cy, cx]:
                        ok = False
                        break
            if not ok:
                continue
            s2 = ((p * ny + ys) * nx + xs) * H + h0of[j]
            if f + pcost[j] < g[s2]:
                g[s2] = f + pcost[j]
                heap_f, heap_s, size = heap_push(heap_f, heap_s, size, g[s2], s2)
        q = 1 - p  # reached from the other posture by a transition q -> p, where it fits
        if not tocc[h, y, x]:
            s2 = ((q * ny + y) * nx + x) * H + h
            if f + tcost[q] < g[s2]:
                g[s2] = f + tcost[q]
                heap_f, heap_s, size = heap_push(heap_f, heap_s, size, g[s2], s2)
    return g.reshape(P, ny, nx, H)


@njit(cache=True)
def corridor_costs(occ, tocc, clear, inside, near, htab, lut, lut_x0, lut_y0, goal_x, goal_y, goal_p, goal_tol, offset, order,
                   roff, h0of, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, tcost, play):
    """Dijkstra backwards from the goal square over the lattice states whose (posture, cell) is
    ``inside`` (P, ny, nx); a state may also end its path by a move to a state q outside,
    at that move's cost plus the heading table at q (:func:`heuristic_at` of ``htab`` and the
    free-space window ``lut``, a lower bound on q's cost-to-go).  Only the cells in ``near``
    (inside, within a move of the outside) are scanned for such exits.  A move from a cell that
    is ``clear`` (no obstacle or map edge within the primitives' reach) is not collision-checked.
    ``occ`` is (layers, 36, ny, nx) [layer, heading] (a primitive's cells in its layer
    ``play[j]``), ``tocc`` (36, ny, nx) where transitions do
    not fit, ``clear`` (P, ny, nx).  The queue is Dial's buckets (no heap).  Returns (ids, vals): ``ids`` (P, ny, nx) numbers the
    cells inside (-1 outside), ``vals[id * 36 + h]`` is the max of the state's cost-to-go found
    here (inf: none) and the heading table -- lower bounds (see ``heuristic.corridor_table``)."""
    H = 36
    P, ny, nx = inside.shape
    ids = np.full((P, ny, nx), -1, dtype=np.int64)
    m = 0
    for p in range(P):
        for y in range(ny):
            for x in range(nx):
                if inside[p, y, x]:
                    ids[p, y, x] = m
                    m += 1
    cp = np.empty(m, dtype=np.int64)
    cy = np.empty(m, dtype=np.int64)
    cx = np.empty(m, dtype=np.int64)
    for p in range(P):
        for y in range(ny):
            for x in range(nx):
                i = ids[p, y, x]
                if i >= 0:
                    cp[i], cy[i], cx[i] = p, y, x
    n = m * H
    g = np.full(n, np.inf)
    closed = np.zeros(n, dtype=np.uint8)
    no_ids = np.full((0, 0, 0), -1, dtype=np.int64)
    no_vals = np.zeros(0)
    for y in range(max(0, goal_y - goal_tol), min(ny, goal_y + goal_tol + 1)):
        for x in range(max(0, goal_x - goal_tol), min(nx, goal_x + goal_tol + 1)):
            i = ids[goal_p, y, x]
            if i >= 0:
                for h in range(H):
                    if not occ[goal_p, h, y, x]:
                        g[i * H + h] = 0.0
    # the exits: a move (or a transition) from a state inside to one outside
    for i in range(m):
        p, y, x = cp[i], cy[i], cx[i]
        if not near[p, y, x]:
            continue
        q = 1 - p
        for h in range(H):
            s = i * H + h
            best = g[s]
            for j in range(offset[p * H + h], offset[p * H + h + 1]):
                x2, y2 = x + pdx[j], y + pdy[j]
                if x2 < 0 or y2 < 0 or x2 >= nx or y2 >= ny or inside[p, y2, x2]:
                    continue
                h2 = (h + pdh[j]) % H
                c = pcost[j] + heuristic_at(htab, lut, lut_x0, lut_y0, no_ids, no_vals, p, y2, x2, h2)
                if c >= best:
                    continue
                ok = True
                for k in range(cell_off[j], cell_off[j + 1]):
                    ux, uy = x + cdx[k], y + cdy[k]
                    if ux < 0 or uy < 0 or ux >= nx or uy >= ny or occ[play[j], h, uy, ux] or occ[play[j], h2, uy, ux]:
                        ok = False
                        break
                if ok:
                    best = c
            if P == 2 and not inside[q, y, x] and not tocc[h, y, x]:
                best = min(best, tcost[p] + heuristic_at(htab, lut, lut_x0, lut_y0, no_ids, no_vals, q, y, x, h))
            g[s] = best
    # Dial's buckets of width w below the cheapest move: a state in bucket b can only lower
    # states into buckets > b, so each bucket's states are final when it is reached
    w = 0.999 * min(pcost.min(), tcost.min())
    top = 0.0
    for s in range(n):
        if g[s] >= 1e17:  # an exit to a state the 2-D table cannot connect to the goal
            g[s] = np.inf
        elif g[s] > top:
            top = g[s]
    nb = int(top / w) + 2
    head = np.full(nb, -1, dtype=np.int64)
    ent_s = np.empty(max(n, 1), dtype=np.int64)
    ent_next = np.empty(max(n, 1), dtype=np.int64)
    ne = 0
    for s in range(n):
        if g[s] < np.inf:
            b = int(g[s] / w)
            ent_s[ne], ent_next[ne], head[b] = s, head[b], ne
            ne += 1
    b = 0
    while b < nb:
        e = head[b]
        if e < 0:
            b += 1
            continue
        head[b] = ent_next[e]
        s = ent_s[e]
        if closed[s]:
            continue
        closed[s] = 1
        f = g[s]
        h = s % H
        i = s // H
        p, y, x = cp[i], cy[i], cx[i]
        for k in range(roff[p * H + h], roff[p * H + h + 1]):  # primitives ending at this heading
            j = order[k]
            xs, ys = x - pdx[j], y - pdy[j]
            if xs < 0 or ys < 0 or xs >= nx or ys >= ny:
                continue
            i2 = ids[p, ys, xs]
            if i2 < 0:
                continue
            s2 = i2 * H + h0of[j]
            if f + pcost[j] >= g[s2]:
                continue
            ok = True
            h0 = h0of[j]
            for c in range(cell_off[j], cell_off[j + 1] if not clear[p, ys, xs] else cell_off[j]):
                ux, uy = xs + cdx[c], ys + cdy[c]
                if ux < 0 or uy < 0 or ux >= nx or uy >= ny or occ[play[j], h0, uy, ux] or occ[play[j], h, uy, ux]:
                    ok = False
                    break
            if ok:
                g[s2] = f + pcost[j]
                head, nb, ent_s, ent_next, ne = bucket_push(head, nb, ent_s, ent_next, ne, s2, int(g[s2] / w))
        q = 1 - p
        if P == 2 and not tocc[h, y, x]:
            i2 = ids[q, y, x]
            if i2 >= 0:
                s2 = i2 * H + h
                if f + tcost[q] < g[s2]:
                    g[s2] = f + tcost[q]
                    head, nb, ent_s, ent_next, ne = bucket_push(head, nb, ent_s, ent_next, ne, s2, int(g[s2] / w))
    for i in range(m):
        for h in range(H):
            g[i * H + h] = max(g[i * H + h], heuristic_at(htab, lut, lut_x0, lut_y0, no_ids, no_vals, cp[i], cy[i],
                                                          cx[i], h))
    return ids, g

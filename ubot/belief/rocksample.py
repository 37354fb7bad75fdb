"""RockSample(n, k) (Smith & Simmons, UAI 2004): the standard large POMDP benchmark, generated.

A rover on an n x n grid knows where k rocks lie but not which are good.  States: the
rover's cell (x, y) and the k rocks' qualities (a bit each, 1 = good), plus one terminal
state: ``n * n * 2^k + 1`` (RockSample(5, 5): 801, RockSample(7, 8): 12,545).  Actions
(``k + 5``): ``north`` (y + 1), ``south``, ``east`` (x + 1), ``west``, ``sample`` and
``check-i`` for each rock.

* Moves are deterministic; a move into the north, south or west wall leaves the rover where
  it is.  ``east`` from the last column (x = n - 1) exits the grid: +10 and the terminal
  state, which is absorbing and worth nothing.
* ``sample`` on a rock's cell: +10 if the rock is good, -10 if bad; the rock is bad after.
  ``sample`` on a cell without a rock: -100 (as in the APPL / ZMDP generators' files).
* ``check-i`` returns ``good`` or ``bad`` for rock i, correct with probability
  ``(1 + eta) / 2``, ``eta = 2^(-d / d0)``, d the Euclidean distance from the rover to rock i
  and ``d0`` the half-efficiency distance (``half_efficiency``, default 20).  Every other
  action observes ``none``.
* Discount 0.95; the rover starts at (0, n // 2) with every rock good with probability 1/2.

The rock cells (``rocks``) default to a fixed draw from ``numpy.random.default_rng(seed)``
over the cells other than the start, so RockSample(n, k, seed=s) is the same problem on
any machine.
"""

from __future__ import annotations

import numpy as np

from .pomdp import POMDP

__all__ = ["rocksample", "rock_cells", "check_accuracy"]


def rock_cells(n: int, k: int, seed: int = 0) -> list[tuple[int, int]]:
    """k distinct cells (x, y) of the n x n grid, none the start (0, n // 2)."""
    start = (0, n // 2)
    cells = [(x, y) for x in range(n) for y in range(n) if (x, y) != start]
    if k > len(cells):
        raise ValueError(f"rocksample: {k} rocks do not fit on a {n} x {n} grid beside the start")
    pick = np.random.default_rng(seed).choice(len(cells), size=k, replace=False)
    return [cells[i] for i in sorted(pick)]


def check_accuracy(distance: float, half_efficiency: float = 20.0) -> float:
    """P(check reports the rock's true quality) at ``distance``: ``(1 + 2^(-d / d0)) / 2``."""
    return 0.5 * (1.0 + 2.0 ** (-distance / half_efficiency))


def rocksample(n: int = 5, k: int = 5, seed: int = 0, rocks: list[tuple[int, int]] | None = None,
               half_efficiency: float = 20.0, discount: float = 0.95) -> POMDP:
    """The RockSample(n, k) POMDP described in the module docstring."""
    if n < 2 or k < 1:
        raise ValueError(f"rocksample: needs n >= 2 and k >= 1, got n={n}, k={k}")
    if not half_efficiency > 0:
        raise ValueError(f"rocksample: half_efficiency must be > 0, got {half_efficiency}")
    rocks = rock_cells(n, k, seed) if rocks is None else [tuple(map(int, r)) for r in rocks]
    if len(rocks) != k or len(set(rocks)) != k or any(not (0 <= x < n and 0 <= y < n) for x, y in rocks):
        raise ValueError(f"rocksample: rocks must be {k} distinct cells of the {n} x {n} grid, got {rocks}")
    n_rock_states = 2 ** k
    S = n * n * n_rock_states + 1
    term = S - 1
    actions = ["north", "south", "east", "west", "sample"] + [f"check-{i}" for i in range(k)]
    A = len(actions)
    observations = ["none", "good", "bad"]

    def index(x, y, m):
        return (x * n + y) * n_rock_states + m

    states = [f"x{x}y{y}r{m:0{k}b}" for x in range(n) for y in range(n) for m in range(n_rock_states)] + ["terminal"]
    T = np.zeros((A, S, S))
    O = np.zeros((A, S, 3))
    R = np.zeros((A, S))
    rock_at = {cell: i for i, cell in enumerate(rocks)}
    moves = {0: (0, 1), 1: (0, -1), 2: (1, 0), 3: (-1, 0)}
    for x in range(n):
        for y in range(n):
            for m in range(n_rock_states):
                s = index(x, y, m)
                for a, (dx, dy) in moves.items():
                    if a == 2 and x == n - 1:
                        T[a, s, term], R[a, s] = 1.0, 10.0
                        continue
                    x2, y2 = min(max(x + dx, 0), n - 1), min(max(y + dy, 0), n - 1)
                    T[a, s, index(x2, y2, m)] = 1.0
                i = rock_at.get((x, y))
                if i is None:
                    T[4, s, s], R[4, s] = 1.0, -100.0
                else:
                    good = (m >> i) & 1
                    T[4, s, index(x, y, m & ~(1 << i))] = 1.0
                    R[4, s] = 10.0 if good else -10.0
                for i, (rx, ry) in enumerate(rocks):
                    a = 5 + i
                    T[a, s, s] = 1.0
                    acc = check_accuracy(float(np.hypot(x - rx, y - ry)), half_efficiency)
                    good = (m >> i) & 1
                    O[a, s, 1], O[a, s, 2] = (acc, 1 - acc) if good else (1 - acc, acc)
    T[:, term, term] = 1.0
    for a in range(5):
        O[a, :, 0] = 1.0
    O[5:, term, :] = [1.0, 0.0, 0.0]
    b0 = np.zeros(S)
    b0[index(0, n // 2, 0):index(0, n // 2, 0) + n_rock_states] = 1.0 / n_rock_states
    p = POMDP(states, actions, observations, T, O, R, discount, b0)
    p.rocks = rocks  # the layout, for callers and tests
    return p

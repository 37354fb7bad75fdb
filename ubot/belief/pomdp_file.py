"""Cassandra's ``.pomdp`` format: reader with line-numbered errors, and a writer.

Supported: ``discount``, ``values: reward|cost``, ``states`` / ``actions`` /
``observations`` by count or by names, ``start:`` (a vector, a state name, or
``start include:`` / ``start exclude:`` lists), and ``T:`` / ``O:`` / ``R:`` entries with
``*`` wildcards, names or indices, in their single-value, row (vector) and matrix forms,
including ``identity`` and ``uniform``.  ``R: a : s : s' : o v`` entries may depend on
the end state and the observation; they are folded into the expected reward
``R[a, s] = sum_{s', z} T O R``.  With ``values: cost`` the values are negated.

Validation: every number must be finite (``1e400`` is refused), every probability in
[0, 1] (refused at its token), every T and O row given and summing to one, the start
distribution non-empty, the discount in [0, 1], names unique and each preamble keyword
given once.  Anything malformed raises :class:`PomdpParseError` naming the file, the line
and the token.

Size limits (checked *before* anything is allocated): at most :data:`MAX_SET_SIZE`
states, actions or observations each, and at most :data:`MAX_DENSE_CELLS` cells in the
dense ``T (A x S x S)`` and ``O (A x S x Z)`` arrays together (480 MB of float64).  The
four-index reward ``R(a, s, s', z)`` is never stored densely: it is kept on the coarse
grid of the indices the ``R:`` entries name (every index never named on an axis shares
one cell), at most :data:`MAX_REWARD_CELLS` cells, so a ``* : * : * : *`` default plus
per-state rewards costs a few kilobytes however many observations there are.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from .pomdp import POMDP

__all__ = ["PomdpParseError", "read_pomdp", "parse_pomdp", "write_pomdp", "format_pomdp",
           "MAX_SET_SIZE", "MAX_DENSE_CELLS", "MAX_REWARD_CELLS"]

KEYWORDS = {"discount", "values", "states", "actions", "observations", "start", "T", "O", "R"}
#: Most states, actions or observations a file may declare.
MAX_SET_SIZE = 20_000
#: Most cells of the dense T and O arrays together (A*S*S + A*S*Z), 480 MB of float64.
MAX_DENSE_CELLS = 60_000_000
#: Most cells of the reward grid over the indices that R: entries name.
MAX_REWARD_CELLS = 20_000_000
_PROB_TOL = 1e-9


class PomdpParseError(ValueError):
    def __init__(self, source: str, line: int, token: str, message: str):
        super().__init__(f"{source}:{line}: {message} (at {token!r})")
        self.source, self.line, self.token = source, line, token


def _tokens(text: str):
    out = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].replace(":", " : ")
        out += [(tok, lineno) for tok in line.split()]
    return out


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
_COUNT = re.compile(r"\d+")


def _is_number(tok: str) -> bool:
    return _NUMBER.fullmatch(tok) is not None


ALL = slice(None)


class _Parser:
    def __init__(self, text: str, source: str):
        self.toks = _tokens(text)
        self.i = 0
        self.source = source
        self.names: dict[str, list] = {}
        self.lookup: dict[str, dict] = {}

    # ------------------------------------------------------------ primitives
    def peek(self, k: int = 0):
        j = self.i + k
        return self.toks[j] if j < len(self.toks) else ("<end of file>", self.toks[-1][1] if self.toks else 1)

    def next(self):
        tok = self.peek()
        self.i += 1
        return tok

    def error(self, message: str, tok=None):
        tok = tok or self.peek()
        raise PomdpParseError(self.source, tok[1], tok[0], message)

    def expect(self, value: str):
        tok = self.next()
        if tok[0] != value:
            self.error(f"expected {value!r}", tok)

    def at_keyword(self) -> bool:
        tok = self.peek()[0]
        return tok in KEYWORDS and self.peek(1)[0] in (":", "include", "exclude")

    def number(self) -> float:
        tok = self.next()
        if not _is_number(tok[0]):
            self.error("expected a number", tok)
        v = float(tok[0])
        if not math.isfinite(v):
            self.error("number is not finite (beyond the float range)", tok)
        return v

    def numbers(self, n: int) -> np.ndarray:
        return np.array([self.number() for _ in range(n)])

    def probability(self) -> float:
        p = self.number()
        if not -_PROB_TOL <= p <= 1 + _PROB_TOL:
            self.error(f"probability {p:.6g} is outside [0, 1]", self.toks[self.i - 1])
        return min(max(p, 0.0), 1.0)

    def probabilities(self, n: int) -> np.ndarray:
        return np.array([self.probability() for _ in range(n)])

    def index(self, kind: str, wildcard: bool = True):
        """``ALL`` for ``*``, else the index of a name or number of ``kind``."""
        tok = self.next()
        names = self.names[kind]
        if tok[0] == "*" and wildcard:
            return ALL
        k = self.lookup[kind].get(tok[0])
        if k is not None:
            return k
        if _COUNT.fullmatch(tok[0]):
            k = int(tok[0])
            if k < len(names):
                return k
            self.error(f"{kind[:-1]} index {k} out of range (there are {len(names)})", tok)
        self.error(f"unknown {kind[:-1]}", tok)

    # ------------------------------------------------------------ grammar
    def preamble(self):
        discount, sign, seen = None, 1.0, set()
        while self.peek()[0] != "<end of file>" and self.peek()[0] not in ("T", "O", "R", "start"):
            tok = self.next()
            if tok[0] not in KEYWORDS:
                self.error("expected a preamble keyword (discount, values, states, actions, observations)", tok)
            if tok[0] in seen:
                self.error(f"'{tok[0]}:' is given twice", tok)
            seen.add(tok[0])
            self.expect(":")
            if tok[0] == "discount":
                discount = self.number()
                if not 0.0 <= discount <= 1.0:
                    self.error(f"discount {discount:.6g} must be in [0, 1]", self.toks[self.i - 1])
            elif tok[0] == "values":
                v = self.next()
                if v[0] not in ("reward", "cost"):
                    self.error("values must be 'reward' or 'cost'", v)
                sign = 1.0 if v[0] == "reward" else -1.0
            else:
                kind = tok[0]
                if _COUNT.fullmatch(self.peek()[0]):
                    count_tok = self.next()
                    if len(count_tok[0]) > 12 or int(count_tok[0]) > MAX_SET_SIZE:
                        self.error(f"{kind} count {count_tok[0]} exceeds the reader's limit of {MAX_SET_SIZE}",
                                   count_tok)
                    n = int(count_tok[0])
                    if n < 1:
                        self.error(f"{kind} needs at least one", count_tok)
                    self.names[kind] = [str(k) for k in range(n)]
                else:
                    names = []
                    while self.peek()[0] != "<end of file>" and not self.at_keyword():
                        name = self.next()
                        if name[0] in (":", "*") or _is_number(name[0]):
                            self.error(f"{kind[:-1]} name must not be ':', '*' or a number", name)
                        names.append(name[0])
                        if len(names) > MAX_SET_SIZE:
                            self.error(f"more than {MAX_SET_SIZE} {kind} (the reader's limit)", name)
                    if not names:
                        self.error(f"{kind} needs a count or names")
                    if len(set(names)) != len(names):
                        dup = next(n for n in names if names.count(n) > 1)
                        self.error(f"duplicate {kind[:-1]} name {dup!r}", self.toks[self.i - 1])
                    self.names[kind] = names
                self.lookup[kind] = {n: k for k, n in enumerate(self.names[kind])}
        for kind in ("states", "actions", "observations"):
            if kind not in self.names:
                self.error(f"missing '{kind}:' in the preamble")
        if discount is None:
            self.error("missing 'discount:' in the preamble")
        return discount, sign

    def parse(self) -> POMDP:
        discount, sign = self.preamble()
        S, A, Z = (len(self.names[k]) for k in ("states", "actions", "observations"))
        cells = A * S * S + A * S * Z
        if cells > MAX_DENSE_CELLS:
            self.error(f"{S} states x {A} actions x {Z} observations need {cells:,} dense T and O cells; "
                       f"the reader's limit is {MAX_DENSE_CELLS:,}", self.toks[self.i - 1])
        T, O = np.zeros((A, S, S)), np.zeros((A, S, Z))
        given = {"T": np.zeros((A, S), bool), "O": np.zeros((A, S), bool)}
        self.rewards: list = []
        start = None
        while self.peek()[0] != "<end of file>":
            tok = self.next()
            if tok[0] == "start":
                if start is not None:
                    self.error("'start:' is given twice", tok)
                start = self.start(S)
            elif tok[0] == "T":
                self.expect(":")
                self._probability_entry(T, given["T"], "states", "states", allow_identity=True)
            elif tok[0] == "O":
                self.expect(":")
                self._probability_entry(O, given["O"], "states", "observations", allow_identity=False)
            elif tok[0] == "R":
                self.expect(":")
                self.entry_R(tok)
            else:
                self.error("expected T:, O:, R: or start:", tok)
        end = (self.toks[-1][1], "<end of file>")
        for name, M in (("T", T), ("O", O)):
            missing = np.argwhere(~given[name])
            if len(missing):
                a, s = missing[0]
                raise PomdpParseError(self.source, *end, f"{name} for action {self.names['actions'][a]!r}, state "
                                      f"{self.names['states'][s]!r} is never given")
            rows = M.sum(axis=2)
            bad = np.argwhere(np.abs(rows - 1) > 1e-4)
            if len(bad):
                a, s = bad[0]
                raise PomdpParseError(self.source, *end, f"{name} row for action {self.names['actions'][a]!r}, state "
                                      f"{self.names['states'][s]!r} sums to {rows[a, s]:.6g}, not 1")
            M /= rows[:, :, None]  # in place: the reader owns M, so the model need not copy it
        R = sign * self.expected_reward(T, O)
        if not np.all(np.isfinite(R)):
            a, s = np.argwhere(~np.isfinite(R))[0]
            raise PomdpParseError(self.source, *end, f"expected reward for action {self.names['actions'][a]!r}, "
                                  f"state {self.names['states'][s]!r} overflows the float range")
        b0 = np.full(S, 1.0 / S) if start is None else start
        return POMDP(self.names["states"], self.names["actions"], self.names["observations"], T, O, R, discount, b0)

    def start(self, S: int) -> np.ndarray:
        mode = "vector"
        if self.peek()[0] in ("include", "exclude"):
            mode = self.next()[0]
        self.expect(":")
        if mode == "vector":
            if _is_number(self.peek()[0]) and not (self.peek(1)[0] == ":"):
                b = self.probabilities(S)
                if abs(b.sum() - 1) > 1e-4:
                    self.error(f"start distribution sums to {b.sum():.6g}, not 1", self.toks[self.i - 1])
                return b
            if self.peek()[0] == "uniform":
                self.next()
                return np.full(S, 1.0 / S)
            k = self.index("states", wildcard=False)
            b = np.zeros(S)
            b[k] = 1.0
            return b
        chosen = set()
        while self.peek()[0] != "<end of file>" and not self.at_keyword():
            chosen.add(self.index("states", wildcard=False))
        if not chosen:
            self.error(f"start {mode} needs at least one state")
        mask = np.zeros(S, dtype=bool)
        mask[list(chosen)] = True
        if mode == "exclude":
            mask = ~mask
            if not mask.any():
                self.error("start exclude leaves no state to start in", self.toks[self.i - 1])
        return mask / mask.sum()

    def _matrix(self, rows: int, cols: int, allow_identity: bool) -> np.ndarray:
        word = self.peek()[0]
        if word == "uniform":
            self.next()
            return np.full((rows, cols), 1.0 / cols)
        if word == "identity":
            if not allow_identity:
                self.error("'identity' is only for T matrices")
            self.next()
            return np.eye(rows)
        return self.probabilities(rows * cols).reshape(rows, cols)

    def _row(self, cols: int) -> np.ndarray:
        if self.peek()[0] == "uniform":
            self.next()
            return np.full(cols, 1.0 / cols)
        return self.probabilities(cols)

    def _probability_entry(self, M, given, row_kind: str, col_kind: str, allow_identity: bool) -> None:
        """``a`` + matrix | ``a : row`` + vector | ``a : row : col p`` into M[a, row, col];
        a partial row starts from zeros."""
        rows, cols = M.shape[1], M.shape[2]
        a = self.index("actions")
        if self.peek()[0] != ":":
            M[a] = self._matrix(rows, cols, allow_identity)
            given[a] = True
            return
        self.next()
        r = self.index(row_kind)
        if self.peek()[0] != ":":
            M[a, r] = self._row(cols)
            given[a, r] = True
            return
        self.next()
        c = self.index(col_kind)
        M[a, r, c] = self.probability()
        given[a, r] = True

    def entry_R(self, keyword) -> None:
        """Record ``R: a : s : s' : z`` (values a number, a Z vector or an S x Z matrix)."""
        S, Z = len(self.names["states"]), len(self.names["observations"])
        a = self.index("actions")
        self.expect(":")
        s = self.index("states")
        if self.peek()[0] != ":":
            self.rewards.append((a, s, ALL, ALL, self.numbers(S * Z).reshape(S, Z), keyword))
            return
        self.next()
        s2 = self.index("states")
        if self.peek()[0] != ":":
            self.rewards.append((a, s, s2, ALL, self.numbers(Z), keyword))
            return
        self.next()
        z = self.index("observations")
        self.rewards.append((a, s, s2, z, self.number(), keyword))

    def expected_reward(self, T: np.ndarray, O: np.ndarray) -> np.ndarray:
        """``R[a, s] = sum_{s', z} T[a, s, s'] O[a, s', z] R(a, s, s', z)``, the last entry
        covering a point winning.  R(a, s, s', z) lives on a grid whose cells are the indices
        some entry names on each axis plus one cell for all the others."""
        A, S, _ = T.shape
        Z = O.shape[2]
        sizes = (A, S, S, Z)
        named = [set(), set(), set(), set()]
        for entry in self.rewards:
            vals = entry[4]
            for ax in range(4):
                if entry[ax] is not ALL:
                    named[ax].add(entry[ax])
            if np.ndim(vals) == 2:  # an S x Z matrix over (s', z)
                named[2].update(range(S))
                named[3].update(range(Z))
            elif np.ndim(vals) == 1:  # a Z vector over z
                named[3].update(range(Z))
        cls = []
        for ax in range(4):
            c = np.zeros(sizes[ax], dtype=np.intp)
            for k, i in enumerate(sorted(named[ax]), 1):
                c[i] = k
            cls.append(c)
        shape = tuple(len(n) + 1 for n in named)
        cells = math.prod(shape)
        if cells > MAX_REWARD_CELLS:
            tok = self.rewards[-1][5]
            self.error(f"the R: entries name so many distinct (a, s, s', z) that their grid needs {cells:,} cells; "
                       f"the reader's limit is {MAX_REWARD_CELLS:,}", tok)
        G = np.zeros(shape)
        for a, s, s2, z, vals, _ in self.rewards:
            ia = ALL if a is ALL else cls[0][a]
            i_s = ALL if s is ALL else cls[1][s]
            # basic indexing first (a view), then the index arrays, which must not be mixed with
            # integers across a slice (numpy would move their axis to the front)
            if np.ndim(vals) == 2:
                G[ia, i_s][..., cls[2][:, None], cls[3][None, :]] = vals
            elif np.ndim(vals) == 1:
                G[ia, i_s, ALL if s2 is ALL else cls[2][s2]][..., cls[3]] = vals
            else:
                G[ia, i_s, ALL if s2 is ALL else cls[2][s2], ALL if z is ALL else cls[3][z]] = vals
        R = np.zeros((A, S))
        onehot_z = np.zeros((Z, shape[3]))
        onehot_z[np.arange(Z), cls[3]] = 1.0
        chunk = max(1, 4_000_000 // max(1, S * shape[3]))
        for a in range(A):
            Oc = O[a] @ onehot_z  # (S', Cz): probability of each z-cell after arriving in s'
            Ga = G[cls[0][a]]  # (Cs, Cs2, Cz)
            W = np.empty((shape[1], S))
            for k0 in range(0, shape[1], chunk):
                W[k0:k0 + chunk] = np.einsum("ksc,sc->ks", Ga[k0:k0 + chunk][:, cls[2], :], Oc)
            for r0 in range(0, S, 1024):
                rows = slice(r0, r0 + 1024)
                R[a, rows] = np.einsum("ij,ij->i", T[a, rows], W[cls[1][rows]])
        return R


def parse_pomdp(text: str, source: str = "<string>") -> POMDP:
    if not text.strip():
        raise PomdpParseError(source, 1, "<end of file>", "empty file")
    return _Parser(text, source).parse()


def read_pomdp(path: str | os.PathLike) -> POMDP:
    path = Path(path)
    return parse_pomdp(path.read_text(), str(path))


def _name(x) -> str:
    s = str(x)
    if not re.fullmatch(r"[A-Za-z0-9_\-.+]+", s) or s in KEYWORDS:
        raise ValueError(f"name {s!r} cannot be written to a .pomdp file (use letters, digits, _-.+)")
    return s


def _names(names) -> str:
    """A count for index-named sets (0, 1, ...), else the names (which may not be numbers)."""
    names = [str(n) for n in names]
    if names == [str(k) for k in range(len(names))]:
        return str(len(names))
    for n in names:
        if re.fullmatch(r"\d+", n):
            raise ValueError(f"name {n!r} is a number: write names that are not numbers, or index them 0..n-1")
    return " ".join(_name(n) for n in names)


def format_pomdp(p: POMDP, comment: str = "") -> str:
    """Explicit T and O matrices per action, R per (action, state)."""
    lines = [f"# {c}" for c in comment.splitlines()] if comment else []
    lines += [f"discount: {p.discount:.12g}", "values: reward",
              "states: " + _names(p.states), "actions: " + _names(p.actions),
              "observations: " + _names(p.observations), "",
              "start:", " ".join(f"{v:.12g}" for v in p.b0), ""]
    for a, name in enumerate(p.actions):
        lines.append(f"T: {_name(name)}")
        lines += [" ".join(f"{v:.12g}" for v in row) for row in p.T[a]]
        lines.append("")
    for a, name in enumerate(p.actions):
        lines.append(f"O: {_name(name)}")
        lines += [" ".join(f"{v:.12g}" for v in row) for row in p.O[a]]
        lines.append("")
    for a, name in enumerate(p.actions):
        for s, sname in enumerate(p.states):
            if p.R[a, s] != 0:
                lines.append(f"R: {_name(name)} : {_name(sname)} : * : * {p.R[a, s]:.12g}")
    return "\n".join(lines) + "\n"


def write_pomdp(p: POMDP, path: str | os.PathLike, comment: str = "") -> Path:
    from ..fileio import atomic_write_text

    return atomic_write_text(path, format_pomdp(p, comment))

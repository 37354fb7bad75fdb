"""Cassandra's ``.pomdp`` format: reader with line-numbered errors, and a writer.

Supported: ``discount``, ``values: reward|cost``, ``states`` / ``actions`` /
``observations`` by count or by names, ``start:`` (a vector, a state name, or
``start include:`` / ``start exclude:`` lists), and ``T:`` / ``O:`` / ``R:`` entries with
``*`` wildcards, names or indices, in their single-value, row (vector) and matrix forms,
including ``identity`` and ``uniform``.  ``R: a : s : s' : o v`` entries may depend on
the end state and the observation; they are folded into the expected reward
``R[a, s] = sum_{s', z} T O R``.  With ``values: cost`` the values are negated.

Anything malformed raises :class:`PomdpParseError` naming the file, the line and the token.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from .pomdp import POMDP

__all__ = ["PomdpParseError", "read_pomdp", "parse_pomdp", "write_pomdp", "format_pomdp"]

KEYWORDS = {"discount", "values", "states", "actions", "observations", "start", "T", "O", "R"}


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


def _is_number(tok: str) -> bool:
    return re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", tok) is not None


class _Parser:
    def __init__(self, text: str, source: str):
        self.toks = _tokens(text)
        self.i = 0
        self.source = source
        self.names: dict[str, list] = {}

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
        return float(tok[0])

    def numbers(self, n: int) -> np.ndarray:
        return np.array([self.number() for _ in range(n)])

    def index(self, kind: str, wildcard: bool = True) -> list[int]:
        tok = self.next()
        names = self.names[kind]
        if tok[0] == "*" and wildcard:
            return list(range(len(names)))
        if tok[0] in names:
            return [names.index(tok[0])]
        if re.fullmatch(r"\d+", tok[0]):
            k = int(tok[0])
            if k < len(names):
                return [k]
            self.error(f"{kind[:-1]} index {k} out of range (there are {len(names)})", tok)
        self.error(f"unknown {kind[:-1]}", tok)

    # ------------------------------------------------------------ grammar
    def parse(self) -> POMDP:
        discount, sign, start = None, 1.0, None
        while self.peek()[0] != "<end of file>" and self.peek()[0] not in ("T", "O", "R", "start"):
            tok = self.next()
            if tok[0] not in KEYWORDS:
                self.error("expected a preamble keyword (discount, values, states, actions, observations)", tok)
            self.expect(":")
            if tok[0] == "discount":
                discount = self.number()
            elif tok[0] == "values":
                v = self.next()
                if v[0] not in ("reward", "cost"):
                    self.error("values must be 'reward' or 'cost'", v)
                sign = 1.0 if v[0] == "reward" else -1.0
            else:
                kind = tok[0]
                if _is_number(self.peek()[0]) and re.fullmatch(r"\d+", self.peek()[0]):
                    n = int(self.next()[0])
                    if n < 1:
                        self.error(f"{kind} needs at least one", self.toks[self.i - 1])
                    self.names[kind] = [str(k) for k in range(n)]
                else:
                    names = []
                    while self.peek()[0] != "<end of file>" and not self.at_keyword():
                        names.append(self.next()[0])
                    if not names:
                        self.error(f"{kind} needs a count or names")
                    if len(set(names)) != len(names):
                        self.error(f"duplicate {kind[:-1]} names")
                    self.names[kind] = names
        for kind in ("states", "actions", "observations"):
            if kind not in self.names:
                self.error(f"missing '{kind}:' in the preamble")
        if discount is None:
            self.error("missing 'discount:' in the preamble")
        S, A, Z = (len(self.names[k]) for k in ("states", "actions", "observations"))
        T = np.full((A, S, S), np.nan)
        O = np.full((A, S, Z), np.nan)
        R4 = np.zeros((A, S, S, Z))
        while self.peek()[0] != "<end of file>":
            tok = self.next()
            if tok[0] == "start":
                start = self.start(S)
            elif tok[0] in ("T", "O", "R"):
                self.expect(":")
                getattr(self, f"entry_{tok[0]}")(T if tok[0] == "T" else O if tok[0] == "O" else R4)
            else:
                self.error("expected T:, O:, R: or start:", tok)
        for name, M in (("T", T), ("O", O)):
            if np.isnan(M).any():
                a, s, _ = np.argwhere(np.isnan(M))[0]
                raise PomdpParseError(self.source, self.toks[-1][1], "<end of file>",
                                      f"{name} for action {self.names['actions'][a]!r}, state "
                                      f"{self.names['states'][s]!r} is never given")
            rows = M.sum(axis=2)
            bad = np.argwhere(np.abs(rows - 1) > 1e-4)
            if len(bad):
                a, s = bad[0]
                raise PomdpParseError(self.source, self.toks[-1][1], "<end of file>",
                                      f"{name} row for action {self.names['actions'][a]!r}, state "
                                      f"{self.names['states'][s]!r} sums to {rows[a, s]:.6g}, not 1")
        R = sign * np.einsum("ast,atz,astz->as", T, O, R4)
        b0 = np.full(S, 1.0 / S) if start is None else start
        return POMDP(self.names["states"], self.names["actions"], self.names["observations"], T, O, R, discount, b0)

    def start(self, S: int) -> np.ndarray:
        mode = "vector"
        if self.peek()[0] in ("include", "exclude"):
            mode = self.next()[0]
        self.expect(":")
        if mode == "vector":
            if _is_number(self.peek()[0]) and not (self.peek(1)[0] == ":"):
                b = self.numbers(S)
                if abs(b.sum() - 1) > 1e-4 or (b < 0).any():
                    self.error(f"start distribution sums to {b.sum():.6g}, not 1", self.toks[self.i - 1])
                return b
            if self.peek()[0] == "uniform":
                self.next()
                return np.full(S, 1.0 / S)
            k = self.index("states", wildcard=False)[0]
            b = np.zeros(S)
            b[k] = 1.0
            return b
        chosen = set()
        while self.peek()[0] != "<end of file>" and not self.at_keyword():
            chosen.update(self.index("states", wildcard=False))
        if not chosen:
            self.error(f"start {mode} needs at least one state")
        mask = np.zeros(S, dtype=bool)
        mask[list(chosen)] = True
        if mode == "exclude":
            mask = ~mask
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
        return self.numbers(rows * cols).reshape(rows, cols)

    def _row(self, cols: int) -> np.ndarray:
        if self.peek()[0] == "uniform":
            self.next()
            return np.full(cols, 1.0 / cols)
        return self.numbers(cols)

    def _probability_entry(self, M, row_kind: str, col_kind: str, allow_identity: bool) -> None:
        """``a`` + matrix | ``a : row`` + vector | ``a : row : col p`` into M[a, row, col];
        a partial row starts from zeros."""
        rows, cols = M.shape[1], M.shape[2]
        a = self.index("actions")
        if self.peek()[0] != ":":
            M[np.ix_(a, range(rows), range(cols))] = self._matrix(rows, cols, allow_identity)
            return
        self.next()
        r = self.index(row_kind)
        if self.peek()[0] != ":":
            M[np.ix_(a, r, range(cols))] = self._row(cols)
            return
        self.next()
        c = self.index(col_kind)
        p = self.number()
        sub = M[np.ix_(a, r, range(cols))]
        sub = np.where(np.isnan(sub), 0.0, sub)
        sub[:, :, c] = p
        M[np.ix_(a, r, range(cols))] = sub

    def entry_T(self, T):
        self._probability_entry(T, "states", "states", allow_identity=True)

    def entry_O(self, O):
        self._probability_entry(O, "states", "observations", allow_identity=False)

    def entry_R(self, R4):
        S, Z = R4.shape[1], R4.shape[3]
        a = self.index("actions")
        self.expect(":")
        s = self.index("states")
        if self.peek()[0] != ":":
            R4[np.ix_(a, s, range(S), range(Z))] = self.numbers(S * Z).reshape(S, Z)
            return
        self.next()
        s2 = self.index("states")
        if self.peek()[0] != ":":
            R4[np.ix_(a, s, s2, range(Z))] = self.numbers(Z)
            return
        self.next()
        z = self.index("observations")
        R4[np.ix_(a, s, s2, z)] = self.number()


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

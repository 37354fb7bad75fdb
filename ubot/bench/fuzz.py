"""Fuzzing the file readers and the command line (issue 19).

For each format -- ``.pomdp`` files, ATG JSON, world maps (JSON legend + PGM), robot
specifications -- ``--examples`` random mutations of valid inputs are fed to the reader.
Each is classified as

* a *clean rejection*: the project's own error (``PomdpParseError``, ``ATGError``,
  ``WorldFileError``, ``SpecError``) naming the file / object and the line or field;
* a *valid accept*: it loads, and an invariant checker written independently of the
  reader (probabilities, finiteness, sizes, a Bayes update, the derived geometry) finds
  nothing wrong;
* a *silent accept*: it loads but the checker finds an invalid model;
* a *crash*: any other exception (or the project's error without a location);
* a *hang*: over ``--limit`` seconds (interrupted by a timer).

``cli_tracebacks`` counts the bad command lines of :data:`BAD_COMMAND_LINES` that did not
exit 2 with one line on stderr (a traceback, an internal error or a run).  Goal: zero
crashes, silent accepts and hangs in every format, zero CLI tracebacks.  Also measured:
the time to read a generated 870-state, 5-action, 30-observation ``.pomdp`` file (the size
of the literature's Tag problem; goal under 1 s).
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import random
import resource
import signal
import tempfile
import time
from pathlib import Path

import numpy as np

from . import BenchResult

FORMATS = ("pomdp", "atg", "world", "spec")
OUTCOMES = ("crashes", "silent_accepts", "hangs", "clean_rejections", "valid_accepts")
DESCRIPTION = __doc__
KEYS = {f"{f}_{o}": f"{f}: mutations that {d}" for f in FORMATS for o, d in (
    ("crashes", "raised another exception (or our error without a location)"),
    ("silent_accepts", "loaded as a model the independent checker finds invalid"),
    ("hangs", "took longer than --limit seconds"),
    ("clean_rejections", "were refused with our error naming file and line / field"),
    ("valid_accepts", "loaded as a model the checker finds valid"))}
KEYS.update({
    "cli_tracebacks": "bad command lines that did not exit 2 with a one-line message",
    "cli_command_lines": "bad command lines tried",
    "pomdp_tag_read_s": "time to read a generated 870 x 5 x 30 .pomdp file (median of 3) [s]",
    "examples_per_format": "mutations per format",
    "peak_rss_mib": "peak resident memory of the whole run (imports included) [MiB]; goal under 1024",
})


class _Hang(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: float):
    def handler(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


class InvalidModel(AssertionError):
    """The independent checker found an invalid model that the reader accepted."""


def _ok(cond: bool, what: str) -> None:
    if not cond:
        raise InvalidModel(what)


# ====================================================================== .pomdp
def random_pomdp(rng: random.Random):
    """A random valid POMDP (1-5 states, 1-3 actions, 1-4 observations; some zeros)."""
    from ..belief.pomdp import POMDP

    S, A, Z = rng.randint(1, 5), rng.randint(1, 3), rng.randint(1, 4)
    nrng = np.random.default_rng(rng.randrange(2**32))

    def rows(n_rows, n_cols):
        M = nrng.dirichlet(np.ones(n_cols), size=(A, n_rows))
        M[M < 0.1] = 0.0
        M[..., 0] += 1e-3
        return M / M.sum(axis=2, keepdims=True)

    named = rng.random() < 0.5
    states = [f"s{k}" for k in range(S)] if named else list(range(S))
    actions = [f"a{k}" for k in range(A)] if named else list(range(A))
    obs = [f"z{k}" for k in range(Z)] if named else list(range(Z))
    R = np.round(nrng.normal(0, 10, size=(A, S)), 3)
    return POMDP(states, actions, obs, rows(S, S), rows(S, Z), R, round(rng.uniform(0, 1), 3),
                 nrng.dirichlet(np.ones(S)))


def check_pomdp(p) -> None:
    """Independent invariants of a loaded POMDP, and a few Bayes updates from b0."""
    S, A, Z = len(p.states), len(p.actions), len(p.observations)
    _ok(S >= 1 and A >= 1 and Z >= 1, "empty sets")
    for names in (p.states, p.actions, p.observations):
        _ok(len(set(map(str, names))) == len(names), "duplicate names")
    for name, M, shape in (("T", p.T, (A, S, S)), ("O", p.O, (A, S, Z))):
        M = np.asarray(M)
        _ok(M.shape == shape, f"{name} shape {M.shape}")
        _ok(bool(np.all(np.isfinite(M))), f"{name} not finite")
        _ok(bool(np.all(M >= 0)), f"{name} negative")
        _ok(bool(np.allclose(M.sum(axis=2), 1.0, atol=1e-6)), f"{name} rows do not sum to 1")
    _ok(np.shape(p.R) == (A, S) and bool(np.all(np.isfinite(p.R))), "R not finite")
    _ok(isinstance(p.discount, float) and 0.0 <= p.discount <= 1.0, "discount")
    b = np.asarray(p.b0, float)
    _ok(b.shape == (S,) and bool(np.all(np.isfinite(b))) and bool(np.all(b >= 0)) and abs(b.sum() - 1) < 1e-6, "b0")
    for a in range(A):
        pred = b @ p.T[a]
        for z in range(Z):
            post = pred * p.O[a][:, z]
            if post.sum() > 0:
                post = post / post.sum()
                _ok(bool(np.all(np.isfinite(post))) and bool(np.all(post >= 0)), "Bayes update not a distribution")


_POMDP_TOKENS = ["-0.35", "1.35", "1e400", "-1e400", "nan", "inf", "*", "uniform", "identity", ":", "0", "1",
                 "999999999999", "100000", "-1", "0.5", "states", "actions", "start", "exclude", "include", "T",
                 "O", "R", "discount", "values", "cost", "reward", "x", "1e308", "+", "#", "2", "-0"]
_POMDP_LINES = ["start exclude: 0 1 2 3 4", "start: 0.5 -0.5", "R: * : * : * : * 1e308", "O: * : * : 0 -0.5",
                "T: * : * : * 1.5", "states: 999999999999", "observations: 100000", "discount: 2",
                "R: * : * : * : * 1e400", "T: * uniform", "O: * uniform", "start include: s0", "start:",
                "T: 0 : 0 : 0 0.3", "R: 0 : 0 : 0 5 6 7"]


def mutate_pomdp(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        kind = rng.random()
        k = rng.randrange(len(lines)) if lines else 0
        if kind < 0.45 and lines:
            toks = lines[k].split()
            if toks:
                j = rng.randrange(len(toks))
                r = rng.random()
                if r < 0.6:
                    toks[j] = rng.choice(_POMDP_TOKENS)
                elif r < 0.8:
                    del toks[j]
                else:
                    toks.insert(j, rng.choice(_POMDP_TOKENS))
                lines[k] = " ".join(toks)
        elif kind < 0.6 and lines:
            del lines[k]
        elif kind < 0.7 and lines:
            lines.insert(k, lines[rng.randrange(len(lines))])
        elif kind < 0.9:
            lines.insert(k, rng.choice(_POMDP_LINES))
        elif kind < 0.95 and lines:
            line = lines[k]
            j = rng.randrange(len(line) + 1)
            lines[k] = line[:j] + rng.choice(":*#.-+e\t\x00\u00e9 0123456789") + line[j + 1:]
        elif lines:
            cut = rng.randrange(len(text))
            return text[:cut]
    return "\n".join(lines) + "\n"


def classify_pomdp(text: str, limit: float = 2.0, source: str = "fuzz.pomdp") -> tuple[str, str]:
    from ..belief.pomdp_file import PomdpParseError, parse_pomdp

    try:
        with _time_limit(limit):
            p = parse_pomdp(text, source)
    except _Hang:
        return "hangs", text[:200]
    except PomdpParseError as exc:
        ok = str(exc).startswith(f"{source}:{exc.line}:") and exc.token
        return ("clean_rejections" if ok else "crashes"), str(exc)
    except Exception as exc:  # noqa: BLE001 - counting what escapes is the point
        return "crashes", f"{type(exc).__name__}: {exc}"
    try:
        check_pomdp(p)
    except InvalidModel as exc:
        return "silent_accepts", str(exc)
    return "valid_accepts", ""


# ====================================================================== ATG JSON
def random_atg(rng: random.Random):
    from ..belief.atg import add_aspect_node, add_outcome, make_atg

    g = make_atg(f"obj{rng.randrange(100)}")
    n = rng.randint(1, 5)
    keys = ["front", "back", "top", "side"]
    for i in range(n):
        feats = [{"type": "artag", "id": rng.randrange(10), "mean": [rng.uniform(-1, 1) for _ in range(3)],
                  "cov": (np.eye(3) * rng.uniform(0.001, 0.1)).tolist()} for _ in range(rng.randint(0, 2))]
        add_aspect_node(g, f"n{i}", rng.choice(keys), feats)
    for i in range(n):
        for action in rng.sample(["PUSH", "ORBIT+90", "LIFT"], rng.randint(0, 2)):
            targets = rng.sample(range(n), rng.randint(1, n))
            p = [rng.randint(1, 9) for _ in targets]
            total = sum(p)
            cost = round(rng.uniform(0.5, 5), 2)
            probs = [q / total for q in p]
            probs[-1] = 1.0 - sum(probs[:-1])
            for t, q in zip(targets, probs):
                add_outcome(g, f"n{i}", action, action.split("+")[0], {"angle": 90} if "+" in action else {},
                            f"n{t}", q, cost)
    return g


def check_atg(g) -> None:
    """Independent invariants of a loaded ATG, then compile it and run a Bayes update per
    action from the uniform belief."""
    from ..belief.belief import bayes_update, check_belief, uniform_prior
    from ..belief.compiled import compile_atgs

    _ok(isinstance(g.graph.get("object"), str) and g.graph["object"] != "", "object name")
    _ok(g.number_of_nodes() >= 1, "no nodes")
    for n, d in g.nodes(data=True):
        asp = d.get("aspect")
        _ok(isinstance(asp, dict) and isinstance(asp.get("key"), str), f"node {n!r} aspect key")
        _ok(isinstance(asp.get("features"), list), f"node {n!r} features")
        for f in asp["features"]:
            m, c = np.asarray(f["mean"], float), np.asarray(f["cov"], float)
            _ok(m.shape == (3,) and c.shape == (3, 3) and np.all(np.isfinite(m)) and np.all(np.isfinite(c)),
                f"node {n!r} feature shapes")
            _ok(np.allclose(c, c.T) and np.linalg.eigvalsh(c).min() >= -1e-9, f"node {n!r} covariance")
    sums: dict = {}
    for u, v, d in g.edges(data=True):
        p, c = d["probability"], d["cost"]
        _ok(type(p) in (int, float) and 0.0 <= p <= 1.0, f"edge {u!r}->{v!r} probability {p!r}")
        _ok(type(c) in (int, float) and math.isfinite(c) and c >= 0, f"edge {u!r}->{v!r} cost {c!r}")
        _ok(isinstance(d["action"], str) and isinstance(d["params"], dict), f"edge {u!r}->{v!r} action/params")
        sums[(u, d["action"])] = sums.get((u, d["action"]), 0.0) + p
    for key, total in sums.items():
        _ok(abs(total - 1.0) < 1e-6, f"{key} probabilities sum to {total}")
    model = compile_atgs([g], eps=0.05)
    b = uniform_prior(model)
    for a in model.actions:
        z = model.aspect_keys[0]
        try:
            out = bayes_update(model, b, a, z)
        except ValueError:
            continue  # a zero likelihood is a legitimate, clean refusal
        check_belief(out, model.n)


_JSON_VALUES = [None, True, False, "1.0", "", "x", -1, 0, 2, 0.5, 1e308, float("nan"), float("inf"), [], {},
                {"name": "PUSH"}, ["front"], [1, 2, 3], [[1, 0, 0], [0, 1, 0]], {"key": 1}]


def _nodes(x, path=()):
    yield path, x
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _nodes(v, path + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _nodes(v, path + (i,))


def _deep(depth: int):
    v: dict = {}
    for _ in range(depth):
        v = {"x": v}
    return v


def mutate_json(data, rng: random.Random, renames=(("edges", "links"),)):
    data = copy.deepcopy(data)
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        paths = [p for p, _ in _nodes(data)]
        path = rng.choice(paths)
        if not path:
            continue
        parent = data
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        r = rng.random()
        if r < 0.55:
            parent[key] = copy.deepcopy(rng.choice(_JSON_VALUES + [_deep(rng.choice((40, 200)))]))
        elif r < 0.75:
            del parent[key]
        elif r < 0.85 and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(parent[key]))
        elif r < 0.92 and isinstance(parent, dict):
            for old, new in renames:
                if key == old:
                    parent[new] = parent.pop(old)
                    break
            else:
                parent[f"extra{rng.randrange(3)}"] = rng.choice(_JSON_VALUES)
        else:
            v = parent[key]
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                parent[key] = v * rng.choice((-1, 0, 1e300, 1.5, -1e-9))
            elif isinstance(v, str):
                parent[key] = rng.choice((v + "x", str(rng.randrange(3)), v.upper()))
    return data


def classify_atg(data_or_text, limit: float = 2.0, folder: Path | None = None) -> tuple[str, str]:
    from ..belief.atg import ATGError, load_atg

    folder = Path(folder or tempfile.mkdtemp())
    path = folder / "fuzz_atg.json"
    text = data_or_text if isinstance(data_or_text, str) else json.dumps(data_or_text)
    path.write_text(text)
    try:
        with _time_limit(limit):
            g = load_atg(path)
    except _Hang:
        return "hangs", text[:200]
    except ATGError as exc:
        return ("clean_rejections" if str(exc).startswith(str(path)) else "crashes"), str(exc)
    except Exception as exc:  # noqa: BLE001
        return "crashes", f"{type(exc).__name__}: {exc}"
    try:
        check_atg(g)
    except InvalidModel as exc:
        return "silent_accepts", str(exc)
    except Exception as exc:  # noqa: BLE001 - an accepted graph that breaks later
        return "silent_accepts", f"accepted, then {type(exc).__name__}: {exc}"
    return "valid_accepts", ""


# ====================================================================== world maps
def random_world(rng: random.Random):
    from ..navigation.world import World

    ny, nx = rng.randint(1, 10), rng.randint(1, 10)
    nrng = np.random.default_rng(rng.randrange(2**32))
    clearance = nrng.choice([0.0, 0.6, 0.95, math.inf], size=(ny, nx))
    flat = nrng.random((ny, nx)) < 0.8
    return World(clearance, flat, round(rng.uniform(0.01, 0.1), 3), (round(rng.uniform(-5, 5), 2),
                                                                      round(rng.uniform(-5, 5), 2)), "fuzz")


def check_world(w, image_shape=None) -> None:
    c = np.asarray(w.clearance)
    _ok(c.ndim == 2 and c.size >= 1, "empty grid")
    _ok(not np.isnan(c).any() and bool(np.all(c >= 0)), "clearance")
    _ok(np.asarray(w.flat).dtype == bool and np.shape(w.flat) == c.shape, "flat")
    _ok(isinstance(w.resolution, float) and math.isfinite(w.resolution) and w.resolution > 0, "resolution")
    _ok(len(w.origin) == 2 and all(isinstance(v, float) and math.isfinite(v) for v in w.origin), "origin")
    _ok(isinstance(w.name, str), "name")
    if image_shape is not None:
        _ok(c.shape == image_shape, "grid shape differs from the image")
    for posture in ("balancing", "prone"):
        m = w.obstacles(posture)
        _ok(m.shape == c.shape and m.dtype == bool, f"{posture} obstacle map")


_PGM_TOKENS = [b"P2", b"P6", b"0", b"-3", b"3.5", b"65535", b"99999", b"#c", b"", b"x", b"256", b"1"]


def mutate_pgm(data: bytes, rng: random.Random) -> bytes:
    header_end = 0
    fields = 0
    while fields < 4 and header_end < len(data):
        while header_end < len(data) and data[header_end:header_end + 1].isspace():
            header_end += 1
        while header_end < len(data) and not data[header_end:header_end + 1].isspace():
            header_end += 1
        fields += 1
    r = rng.random()
    if r < 0.4:
        toks = data[:header_end].split()
        toks[rng.randrange(len(toks))] = rng.choice(_PGM_TOKENS)
        return b" ".join(toks) + data[header_end:]
    if r < 0.6:
        return data[:rng.randrange(len(data) + 1)]
    if r < 0.75:
        return data + bytes(rng.randrange(1, 5))
    body = bytearray(data)
    if len(body) > header_end + 1:
        body[rng.randrange(header_end + 1, len(body))] = rng.randrange(256)
    return bytes(body)


def classify_world(legend, pgm: bytes, limit: float = 2.0, folder: Path | None = None) -> tuple[str, str]:
    from ..navigation.world import WorldFileError, load_world

    folder = Path(folder or tempfile.mkdtemp())
    path = folder / "fuzz_world.json"
    path.write_text(legend if isinstance(legend, str) else json.dumps(legend))
    (folder / "fuzz_world.pgm").write_bytes(pgm)
    try:
        with _time_limit(limit):
            w = load_world(path)
    except _Hang:
        return "hangs", str(legend)[:200]
    except WorldFileError as exc:
        return ("clean_rejections" if str(path) in str(exc) or str(folder) in str(exc) else "crashes"), str(exc)
    except Exception as exc:  # noqa: BLE001
        return "crashes", f"{type(exc).__name__}: {exc}"
    try:
        check_world(w)
    except InvalidModel as exc:
        return "silent_accepts", str(exc)
    except Exception as exc:  # noqa: BLE001
        return "silent_accepts", f"accepted, then {type(exc).__name__}: {exc}"
    return "valid_accepts", ""


# ====================================================================== specs
_SPEC_VALUES = [0, -1, 1e-6, 1e6, float("nan"), float("inf"), True, "0.5", None, (1,), (100.0, -60.0), (0, "x"),
                0.025, 3.0]


def _scaled(old, factor: float, rng: random.Random):
    """``old * factor`` for a real number (an int stays an int half the time), else a pool value."""
    if isinstance(old, bool) or not isinstance(old, (int, float)):
        return rng.choice(_SPEC_VALUES)
    if isinstance(old, int) and rng.random() < 0.5:
        return int(old * factor)
    return old * factor


def mutate_spec(rng: random.Random, variant: str | None = None):
    """(kwargs for RobotSpec, description of the mutation) from a valid variant."""
    import dataclasses

    from ..plant.specs import get_spec

    s = get_spec(variant or rng.choice(("ubot6", "ubot7")))
    body, joints, seas = s.body, dict(s.joints), dict(s.seas)
    kw = dict(variant=s.variant, head_joints=s.head_joints)
    what = []
    for _ in range(rng.choice((1, 1, 2))):
        r = rng.random()
        value = rng.choice(_SPEC_VALUES) if rng.random() < 0.6 else None
        if r < 0.5:
            fld = rng.choice([f.name for f in dataclasses.fields(body)])
            old = getattr(body, fld)
            new = value if value is not None else _scaled(old, math.exp(rng.uniform(-2.5, 1.5)), rng)
            body = dataclasses.replace(body, **{fld: new})
            what.append(f"body.{fld}={new!r}")
        elif r < 0.75:
            name = rng.choice(sorted(joints))
            fld = rng.choice(("continuous_torque", "max_speed_deg", "range_deg"))
            old = getattr(joints[name], fld)
            new = value if value is not None or old is None else (
                tuple(_scaled(v, rng.uniform(-2, 2), rng) for v in old) if isinstance(old, tuple)
                else _scaled(old, rng.uniform(-1, 3), rng))
            joints[name] = dataclasses.replace(joints[name], **{fld: new})
            what.append(f"joints[{name}].{fld}={new!r}")
        elif r < 0.85 and seas:
            name = rng.choice(sorted(seas))
            fld = rng.choice(("stiffness", "max_deflection", "rotor_inertia", "gear_ratio", "sensor_levels"))
            new = value if value is not None else _scaled(getattr(seas[name], fld), rng.uniform(-1, 3), rng)
            seas[name] = dataclasses.replace(seas[name], **{fld: new})
            what.append(f"seas[{name}].{fld}={new!r}")
        elif r < 0.92:
            kw["variant"] = rng.choice(("ubot8", "", None, "UBOT6", s.variant))
            what.append(f"variant={kw['variant']!r}")
        else:
            name = rng.choice(sorted(joints))
            del joints[name]
            what.append(f"del joints[{name}]")
    kw.update(body=body, joints=joints, seas=seas)
    return kw, "; ".join(what)


def check_robot(spec, robot) -> None:
    """Independent checks of a described robot: sizes, masses and inertias positive and
    finite, inertias physical, the total mass that of the spec."""
    total = 0.0
    for link in robot.links:
        i = link.inertial
        _ok(isinstance(i.mass, float) and math.isfinite(i.mass) and i.mass > 0, f"link {link.name} mass {i.mass}")
        total += i.mass
        m = sorted(i.inertia)
        _ok(all(math.isfinite(v) and v > 0 for v in m), f"link {link.name} inertia {i.inertia}")
        _ok(m[0] + m[1] >= m[2] * (1 - 1e-9), f"link {link.name} inertia triangle {i.inertia}")
        for g in link.visuals + link.collisions:
            sh = g.shape
            dims = list(getattr(sh, "size", ())) + [getattr(sh, a) for a in ("radius", "length") if hasattr(sh, a)]
            _ok(dims and all(math.isfinite(v) and v > 0 for v in dims), f"geometry {g.name} {sh}")
    _ok(abs(total - spec.body.mass) < 1e-6 * spec.body.mass, f"total mass {total} != {spec.body.mass}")
    for j in robot.joints:
        if j.lower is not None and j.upper is not None:
            _ok(math.isfinite(j.lower) and math.isfinite(j.upper) and j.lower < j.upper, f"joint {j.name} limits")
        _ok(j.velocity is None or (math.isfinite(j.velocity) and j.velocity > 0), f"joint {j.name} velocity")
        _ok(math.isfinite(j.effort) and j.effort >= 0, f"joint {j.name} effort")


def classify_spec(kw: dict, limit: float = 2.0, drake: bool = False) -> tuple[str, str]:
    from ..plant.generate import describe
    from ..plant.specs import RobotSpec, SpecError

    try:
        with _time_limit(limit):
            spec = RobotSpec(**kw)
            robot = describe(spec)
    except _Hang:
        return "hangs", str(kw.get("variant"))
    except SpecError as exc:
        msg = str(exc)
        ok = ("spec " in msg or "robot '" in msg) and "field" in msg
        return ("clean_rejections" if ok else "crashes"), msg
    except Exception as exc:  # noqa: BLE001
        return "crashes", f"{type(exc).__name__}: {exc}"
    try:
        check_robot(spec, robot)
        if drake:
            from pydrake.multibody.plant import MultibodyPlant

            from ..plant.build import AddUbot

            plant = MultibodyPlant(1e-3)
            AddUbot(plant, spec)
            plant.Finalize()
            ctx = plant.CreateDefaultContext()
            _ok(abs(plant.CalcTotalMass(ctx) - spec.body.mass) < 1e-6 * spec.body.mass, "Drake total mass")
    except InvalidModel as exc:
        return "silent_accepts", str(exc)
    except SpecError as exc:
        return "clean_rejections", str(exc)
    except Exception as exc:  # noqa: BLE001
        return "silent_accepts", f"accepted, then {type(exc).__name__}: {exc}"
    return "valid_accepts", ""


# ====================================================================== command line
BAD_COMMAND_LINES = [
    *[["simulate", "balance", opt, v] for opt in ("--speed", "--turn")
      for v in ("nan@0.5", "0.5@inf", "inf@0.5", "0.5@-1", "x@1", "0.5@nan", "@1", "1@2@3", "")],
    *[["simulate", "balance", "--push", v] for v in ("60N@nan", "nanN@1s", "1e400N@1s", "60N@1s/0", "60N@1s/-1",
                                                     "60N@-1s", "60N@1.2.3s", "60", "N@1s", "60N@1s/inf")],
    *[["simulate", "balance", "--tilt", v] for v in ("nan", "inf", "-inf", "90", "-95", "x")],
    *[["simulate", "balance", "--duration", v] for v in ("0", "-1", "nan", "inf", "1e9")],
    ["simulate", "balance", "--controller", "pid"],
    ["simulate", "balance", "--variant", "ubot8"],
    ["simulate", "balance", "--html", "/proc/no/such/page.html"],
    *[["simulate", "postures", "--friction", v] for v in ("-1", "0", "nan", "inf")],
    *[["simulate", "postures", "--body-height", v] for v in ("-0.3", "nan")],
    ["simulate", "postures", "--through", "balancing", "flying"],
    ["simulate", "postures", "--through", "prone", "prone"],
    ["simulate", "postures", "--through", "prone"],
    *[["view", "--port", v] for v in ("-1", "0", "1", "80", "99999", "x", "1.5")],
    *[["view", "--simulate", v] for v in ("-5", "nan", "inf")],
    *[["view", "--duration", v] for v in ("-1", "inf")],
    ["view", "--body-height", "nan"],
    ["view", "--posture", "flying"],
    ["view", "--html", "/etc/hostname/x.html"],
    *[["demo", a, v] for a, v in (("--serve", "nan"), ("--serve", "-1"), ("--table-height", "nan"),
                                  ("--table-height", "-1"), ("--out", "/etc/hostname/x.html"))],
    ["export", "-o", "/etc/hostname/x.sdf"],
    ["export", "--format", "obj", "-o", "/tmp/x.obj"],
    ["bench", "navigation", "--repeats", "0"],
    ["bench", "navigation", "--repeats", "-3"],
    ["bench", "plant", "--json", "/proc/no/such/dir/x.json"],
    ["bench", "abp", "--trials", "0"],
    ["bench", "balance", "--survival-forces", "nan"],
    ["bench", "balance", "--survival-forces", "0"],
    ["bench", "plant", "--duration", "-1"],
    ["bench", "pomdp", "--runs", "0"],
    ["bench", "pomdp", "--hallway-budget", "inf"],
    ["bench", "postures", "--scoot-distance", "inf"],
    ["bench", "fuzz", "--examples", "0"],
    ["bench", "fuzz", "--limit", "nan"],
    ["bench", "nosuch"],
    ["nosuch"],
]


def run_cli_line(argv: list[str], main) -> tuple[int, str]:
    """Run ``ubot argv`` in this process through the CLI's entry point ``main`` (handed in by the
    CLI that runs this bench, so the bench does not import the layer above it); (exit status, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # pragma: no cover - main returns instead
            code = exc.code if isinstance(exc.code, int) else 2
        except BaseException as exc:  # noqa: BLE001
            return -1, f"escaped main(): {type(exc).__name__}: {exc}"
    return code, err.getvalue()


def cli_refuses_cleanly(argv: list[str], main) -> bool:
    code, err = run_cli_line(argv, main)
    lines = err.strip().splitlines()
    return code == 2 and len(lines) == 1 and "Traceback" not in err


# ====================================================================== the benchmark
def add_arguments(parser) -> None:
    from ..argtypes import finite_float, positive_int

    parser.add_argument("--examples", type=positive_int, default=1000, help="mutations per format (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--limit", type=finite_float(0.0, lo_open=True, what="--limit"), default=2.0,
                        help="seconds before an input counts as a hang (default 2)")
    parser.add_argument("--drake-every", type=positive_int, default=10,
                        help="parse every Nth accepted spec in Drake too (default 10)")
    parser.add_argument("--show", type=int, default=3, help="print this many examples of each failure kind")


def tag_like_text(S: int = 870, A: int = 5, Z: int = 30, seed: int = 0) -> str:
    """A Tag-sized ``.pomdp`` file: 4 successors per (a, s), one observation per state."""
    nrng = np.random.default_rng(seed)
    lines = ["discount: 0.95", f"states: {S}", f"actions: {A}", f"observations: {Z}", "start: uniform"]
    for a in range(A):
        for s in range(S):
            p = np.round(nrng.dirichlet(np.ones(4)), 6)
            p[-1] = 1 - p[:-1].sum()
            lines += [f"T: {a} : {s} : {t} {q:.6f}" for t, q in zip(nrng.choice(S, 4, replace=False), p)]
    lines += [f"O: * : {s} : {s % Z} 1.0" for s in range(S)]
    lines.append("R: * : * : * : * -1")
    lines += [f"R: {A - 1} : {s} : * : * 10" for s in range(0, S, 31)]
    return "\n".join(lines) + "\n"


def run(args) -> BenchResult:
    from ..belief.atg import atg_to_json
    from ..belief.pomdp_file import format_pomdp, parse_pomdp
    from ..navigation.world import save_world
    from ..shared_data import shared_dir

    rng = random.Random(args.seed)
    n = args.examples
    counts = {f: dict.fromkeys(OUTCOMES, 0) for f in FORMATS}
    examples: dict = {}

    def record(fmt, outcome, detail):
        counts[fmt][outcome] += 1
        if outcome in ("crashes", "silent_accepts", "hangs"):
            examples.setdefault((fmt, outcome), []).append(detail)

    tiger = Path(shared_dir("pomdp", "Tiger.pomdp")).read_text()
    for k in range(n):
        base = tiger if k % 3 == 0 else format_pomdp(random_pomdp(rng))
        record("pomdp", *classify_pomdp(mutate_pomdp(base, rng), args.limit))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for _ in range(n):
            data = json.loads(json.dumps(atg_to_json(random_atg(rng))))
            if rng.random() < 0.05:
                text = json.dumps(data)
                cut = rng.randrange(len(text))
                record("atg", *classify_atg(text[:cut] + rng.choice(("", "[" * 5000, "\x00", "NaN")), args.limit,
                                            folder))
            else:
                record("atg", *classify_atg(mutate_json(data, rng), args.limit, folder))
        for _ in range(n):
            wdir = folder / "w"
            wdir.mkdir(exist_ok=True)
            path = save_world(random_world(rng), wdir / "base.json")
            legend = json.loads(path.read_text())
            legend["image"] = "fuzz_world.pgm"
            pgm = (wdir / "base.pgm").read_bytes()
            if rng.random() < 0.6:
                legend = mutate_json(legend, rng, renames=(("levels", "level"), ("origin", "offset")))
            else:
                pgm = mutate_pgm(pgm, rng)
            record("world", *classify_world(legend, pgm, args.limit, folder))
    accepted = 0
    for _ in range(n):
        kw, what = mutate_spec(rng)
        outcome, detail = classify_spec(kw, args.limit)
        if outcome == "valid_accepts":
            accepted += 1
            if accepted % args.drake_every == 0:
                outcome, detail = classify_spec(kw, args.limit, drake=True)
        record("spec", outcome, f"{what}: {detail}")
    main = getattr(args, "cli_main", None)
    if main is None:
        raise RuntimeError("bench fuzz: run it as `ubot bench fuzz` (the CLI hands in its entry point, args.cli_main)")
    cli_bad = [argv for argv in BAD_COMMAND_LINES if not cli_refuses_cleanly(argv, main)]
    times = []
    text = tag_like_text()
    for _ in range(3):
        t0 = time.perf_counter()
        parse_pomdp(text)
        times.append(time.perf_counter() - t0)

    figures = {f"{f}_{o}": counts[f][o] for f in FORMATS for o in OUTCOMES}
    figures.update(cli_tracebacks=len(cli_bad), cli_command_lines=len(BAD_COMMAND_LINES),
                   pomdp_tag_read_s=float(np.median(times)), examples_per_format=n,
                   peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    rows = [[f, *(counts[f][o] for o in OUTCOMES)] for f in FORMATS]
    notes = [f"cli: {len(cli_bad)} of {len(BAD_COMMAND_LINES)} bad command lines not refused cleanly"
             + "".join(f"\n  ubot {' '.join(a)}" for a in cli_bad[:args.show]),
             f"870 x 5 x 30 .pomdp read in {np.median(times):.3f} s (median of 3); "
             f"peak memory {figures['peak_rss_mib']:.0f} MiB"]
    for (fmt, outcome), items in sorted(examples.items()):
        notes.append(f"{fmt} {outcome} ({len(items)}), e.g.:" + "".join(f"\n  {d[:300]}" for d in items[:args.show]))
    return BenchResult(["format", *OUTCOMES], rows, figures, notes)

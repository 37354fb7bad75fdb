"""Aspect transition graphs (ATGs), Sec. 4.2.1.

An ATG is a ``networkx.MultiDiGraph`` for one object (or environment):

* graph attribute ``object``: the object's name;
* nodes are *aspect nodes*; each carries ``aspect`` (a dict: ``key`` -- a string naming
  the feature constellation, equal for perceptually identical nodes -- and ``features``,
  a list of ``{"type", "id", "mean": [3], "cov": [[3]*3]}`` in the object frame, Fig. 4.5)
  and any other attributes (e.g. an ARcube node's ``faces``).  Several aspect nodes may
  share one aspect;
* edges are action outcomes: ``action`` (the planning label, e.g. ``"ORBIT+90"``),
  ``type`` (``"ORBIT"``), ``params`` (object-frame parameters), ``probability`` and
  ``cost`` (expected execution time, s).  The probabilities of one (node, action) add up
  to 1 within 1e-9.

:func:`validate_atg` checks all of that; :func:`load_atg` reads networkx node-link JSON
and validates *before* building anything, raising :class:`ATGError` (a ``ValueError``)
that names the object, node and field.
"""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np

__all__ = ["ATGError", "Feature", "make_atg", "add_aspect_node", "add_outcome", "validate_atg",
           "atg_to_json", "atg_from_json", "save_atg", "load_atg", "action_table", "PROBABILITY_TOL"]

PROBABILITY_TOL = 1e-9


class ATGError(ValueError):
    """An ATG is malformed; the message names object, node and field."""


@dataclass(frozen=True)
class Feature:
    """One feature of an aspect: type, id, mean position and 3x3 covariance (object frame)."""

    type: str
    id: int | str
    mean: tuple[float, float, float]
    cov: tuple[tuple[float, ...], ...]

    def to_dict(self) -> dict:
        return {"type": self.type, "id": self.id, "mean": list(map(float, self.mean)),
                "cov": [list(map(float, row)) for row in self.cov]}


def make_atg(name: str) -> nx.MultiDiGraph:
    return nx.MultiDiGraph(object=name)


def add_aspect_node(g: nx.MultiDiGraph, node, aspect_key: str, features: list[Feature] | list[dict], **attrs) -> None:
    feats = [f.to_dict() if isinstance(f, Feature) else dict(f) for f in features]
    g.add_node(node, aspect={"key": aspect_key, "features": feats}, **attrs)


def add_outcome(g: nx.MultiDiGraph, node, action: str, type_: str, params: dict, target, probability: float,
                cost: float) -> None:
    g.add_edge(node, target, action=action, type=type_, params=params, probability=float(probability),
               cost=float(cost))


def _check_features(obj, node, aspect) -> None:
    if not isinstance(aspect, dict) or "key" not in aspect or "features" not in aspect:
        raise ATGError(f"ATG '{obj}' node {node!r}: field 'aspect' needs 'key' and 'features'")
    if not isinstance(aspect["key"], str) or not aspect["key"]:
        raise ATGError(f"ATG '{obj}' node {node!r}: aspect key {aspect['key']!r} must be a non-empty string")
    if not isinstance(aspect["features"], list):
        raise ATGError(f"ATG '{obj}' node {node!r}: field 'features' must be a list")
    for i, f in enumerate(aspect["features"]):
        if not isinstance(f, dict):
            raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} must be a mapping")
        for fld in ("type", "id", "mean", "cov"):
            if fld not in f:
                raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} is missing field '{fld}'")
        m = f["mean"]
        if not (isinstance(m, (list, tuple, np.ndarray)) and len(m) == 3 and all(_is_real(v) for v in m)):
            raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} field 'mean' = {f['mean']!r} "
                           "must be 3 finite numbers")
        c = f["cov"]
        rows_ok = isinstance(c, (list, tuple, np.ndarray)) and len(c) == 3 and all(
            isinstance(r, (list, tuple, np.ndarray)) and len(r) == 3 and all(_is_real(v) for v in r) for r in c)
        cov = np.asarray(c, dtype=float) if rows_ok else None
        if cov is None:
            raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} field 'cov' must be a finite 3x3 matrix")
        if not np.allclose(cov, cov.T) or np.linalg.eigvalsh(cov).min() < -1e-12:
            raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} field 'cov' is not a covariance "
                           "(symmetric, positive semi-definite)")


def action_table(g: nx.MultiDiGraph) -> dict:
    """{node: {action: [(target, probability, cost, type, params), ...]}}."""
    table: dict = defaultdict(lambda: defaultdict(list))
    for u, v, data in g.edges(data=True):
        table[u][data["action"]].append((v, data["probability"], data["cost"], data["type"], data["params"]))
    return table


def validate_atg(g: nx.MultiDiGraph) -> None:
    """Raise :class:`ATGError` on any malformed node or edge (see the module docstring)."""
    obj = g.graph.get("object")
    if not obj:
        raise ATGError("ATG without graph attribute 'object' (its name)")
    if g.number_of_nodes() == 0:
        raise ATGError(f"ATG '{obj}' has no aspect nodes")
    for node, data in g.nodes(data=True):
        if "aspect" not in data:
            raise ATGError(f"ATG '{obj}' node {node!r}: missing field 'aspect'")
        _check_features(obj, node, data["aspect"])
    for u, v, data in g.edges(data=True):
        for fld in ("action", "type", "params", "probability", "cost"):
            if fld not in data:
                raise ATGError(f"ATG '{obj}' node {u!r}: edge to {v!r} is missing field '{fld}'")
        for fld in ("action", "type"):
            if not isinstance(data[fld], str) or not data[fld]:
                raise ATGError(f"ATG '{obj}' node {u!r}: edge to {v!r} field '{fld}' = {data[fld]!r} "
                               "must be a non-empty string")
        if not isinstance(data["params"], dict):
            raise ATGError(f"ATG '{obj}' node {u!r} action '{data['action']}': field 'params' must be a mapping")
        p, c = data["probability"], data["cost"]
        if not _is_real(p) or not 0.0 <= float(p) <= 1.0:
            raise ATGError(f"ATG '{obj}' node {u!r} action '{data['action']}': field 'probability' = {p!r} "
                           "must be a number in [0, 1]")
        if not _is_real(c) or float(c) < 0.0:
            raise ATGError(f"ATG '{obj}' node {u!r} action '{data['action']}': field 'cost' = {c!r} "
                           "must be a finite number >= 0")
    for node, actions in action_table(g).items():
        for action, outcomes in actions.items():
            total = sum(o[1] for o in outcomes)
            if abs(total - 1.0) > PROBABILITY_TOL:
                raise ATGError(f"ATG '{obj}' node {node!r} action '{action}': outcome probabilities sum to "
                               f"{total:.12g}, not 1")
            costs = {o[2] for o in outcomes}
            if len(costs) > 1:
                raise ATGError(f"ATG '{obj}' node {node!r} action '{action}': outcomes disagree on field "
                               f"'cost' ({sorted(costs)})")


def atg_to_json(g: nx.MultiDiGraph) -> dict:
    validate_atg(g)
    return nx.node_link_data(g, edges="edges")


#: Deepest nesting of lists and objects an ATG file may have (``params`` included).
MAX_JSON_DEPTH = 32


def _depth_path(x, limit: int):
    """The JSON path of the first value nested deeper than ``limit``, or None (iterative,
    so a hostile file cannot exhaust the recursion limit)."""
    stack = [(x, "$", 0)]
    while stack:
        v, path, d = stack.pop()
        if d > limit:
            return path
        if isinstance(v, dict):
            stack += [(w, f"{path}.{k}", d + 1) for k, w in v.items()]
        elif isinstance(v, list):
            stack += [(w, f"{path}[{i}]", d + 1) for i, w in enumerate(v)]
    return None


def _is_real(x) -> bool:
    """A finite JSON number (``true`` and ``"1.0"`` are not numbers)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)) \
        and math.isfinite(x)


def _node_id_ok(x) -> bool:
    if isinstance(x, list):
        return len(x) > 0 and all(_node_id_ok(v) for v in x)
    return isinstance(x, str) or (isinstance(x, int) and not isinstance(x, bool))


def _check_json(data, where: str) -> None:
    """Types, ranges and references of node-link data, each error naming its JSON path."""
    def fail(path, message):
        raise ATGError(f"{where}{path}: {message}")

    if not isinstance(data, dict):
        fail("$", "expected a JSON object (networkx node-link data)")
    deep = _depth_path(data, MAX_JSON_DEPTH)
    if deep is not None:
        fail(deep, f"nested deeper than {MAX_JSON_DEPTH} levels")
    graph = data.get("graph")
    if not isinstance(graph, dict):
        fail("$.graph", "missing field 'graph.object' (the object's name)")
    obj = graph.get("object")
    if not isinstance(obj, str) or not obj:
        fail("$.graph.object", f"missing field 'graph.object' (the object's name); got {obj!r}")
    obj = f"ATG '{obj}'"
    if data.get("multigraph", False) is not True or data.get("directed", False) is not True:
        fail("$", f"{obj}: must be a directed multigraph ('directed' and 'multigraph' true)")
    if "edges" in data and "links" in data:
        fail("$", f"{obj}: both 'edges' and 'links' given; use one")
    ekey = "edges" if "edges" in data else "links"
    nodes, edges = data.get("nodes"), data.get(ekey)
    if not isinstance(nodes, list) or not isinstance(edges, list):
        fail("$", f"{obj}: fields 'nodes' and 'edges' (or networkx's older 'links') must be lists")
    ids = set()
    for i, n in enumerate(nodes):
        path = f"$.nodes[{i}]"
        if not isinstance(n, dict):
            fail(path, f"{obj}: a node must be an object, got {type(n).__name__}")
        if "id" not in n:
            fail(path, f"{obj}: a node is missing field 'id'")
        if not _node_id_ok(n["id"]):
            fail(f"{path}.id", f"{obj}: node id {n['id']!r} must be a string, an integer or a list of them")
        nid = _hashable(n["id"])
        if nid in ids:
            fail(f"{path}.id", f"{obj}: duplicate node id {n['id']!r}")
        ids.add(nid)
        node = f"{obj} node {nid!r}"
        if "aspect" not in n:
            fail(path, f"{node}: missing field 'aspect'")
        asp = n["aspect"]
        if not isinstance(asp, dict) or "key" not in asp or "features" not in asp:
            fail(f"{path}.aspect", f"{node}: field 'aspect' needs 'key' and 'features'")
        if not isinstance(asp["key"], str) or not asp["key"]:
            fail(f"{path}.aspect.key", f"{node}: aspect key {asp['key']!r} must be a non-empty string")
        if not isinstance(asp["features"], list):
            fail(f"{path}.aspect.features", f"{node}: field 'features' must be a list")
        for k, f in enumerate(asp["features"]):
            fp = f"{path}.aspect.features[{k}]"
            if not isinstance(f, dict):
                fail(fp, f"{node}: feature {k} must be an object")
            for fld in ("type", "id", "mean", "cov"):
                if fld not in f:
                    fail(fp, f"{node}: feature {k} is missing field '{fld}'")
            if not isinstance(f["type"], str):
                fail(f"{fp}.type", f"{node}: feature {k} field 'type' = {f['type']!r} must be a string")
            if not (isinstance(f["id"], str) or (isinstance(f["id"], int) and not isinstance(f["id"], bool))):
                fail(f"{fp}.id", f"{node}: feature {k} field 'id' = {f['id']!r} must be a string or an integer")
            m = f["mean"]
            if not (isinstance(m, list) and len(m) == 3 and all(_is_real(v) for v in m)):
                fail(f"{fp}.mean", f"{node}: feature {k} field 'mean' = {m!r} must be 3 finite numbers")
            c = f["cov"]
            if not (isinstance(c, list) and len(c) == 3
                    and all(isinstance(r, list) and len(r) == 3 and all(_is_real(v) for v in r) for r in c)):
                fail(f"{fp}.cov", f"{node}: feature {k} field 'cov' must be a finite 3x3 matrix")
    for i, e in enumerate(edges):
        path = f"$.{ekey}[{i}]"
        if not isinstance(e, dict):
            fail(path, f"{obj}: an edge must be an object, got {type(e).__name__}")
        for end in ("source", "target"):
            if end not in e:
                fail(path, f"{obj}: an edge is missing field '{end}'")
            if not _node_id_ok(e[end]) or _hashable(e[end]) not in ids:
                fail(f"{path}.{end}", f"{obj} node {e.get('source')!r}: edge to node {e[end]!r}, which does not exist")
        node = f"{obj} node {_hashable(e['source'])!r}"
        for fld in ("action", "type", "params", "probability", "cost"):
            if fld not in e:
                fail(path, f"{node}: edge to {e['target']!r} is missing field '{fld}'")
        for fld in ("action", "type"):
            if not isinstance(e[fld], str) or not e[fld]:
                fail(f"{path}.{fld}", f"{node}: field '{fld}' = {e[fld]!r} must be a non-empty string")
        act = f"{node} action '{e['action']}'"
        if not isinstance(e["params"], dict):
            fail(f"{path}.params", f"{act}: field 'params' = {e['params']!r} must be an object")
        p, c = e["probability"], e["cost"]
        if not _is_real(p) or not 0.0 <= p <= 1.0:
            fail(f"{path}.probability", f"{act}: field 'probability' = {p!r} must be a number in [0, 1]")
        if not _is_real(c) or c < 0.0:
            fail(f"{path}.cost", f"{act}: field 'cost' = {c!r} must be a finite number >= 0")
        if "key" in e and not (isinstance(e["key"], (str, int)) and not isinstance(e["key"], bool)):
            fail(f"{path}.key", f"{act}: edge field 'key' = {e['key']!r} must be a string or an integer")


def atg_from_json(data: dict, source: str = "<json>") -> nx.MultiDiGraph:
    """Validate node-link JSON, then build the graph (a bad file builds nothing).  Both
    ``"edges"`` and networkx's older ``"links"`` key are read."""
    where = f"{source}: "
    _check_json(data, where)
    data = json.loads(json.dumps(data))  # a private copy; lists for tuple-ish ids are made hashable below
    if "links" in data:
        data["edges"] = data.pop("links")
    for n in data["nodes"]:
        n["id"] = _hashable(n["id"])
    for e in data["edges"]:
        e["source"], e["target"] = _hashable(e["source"]), _hashable(e["target"])
    g = nx.node_link_graph(data, directed=True, multigraph=True, edges="edges")
    try:
        validate_atg(g)
    except ATGError as exc:
        raise ATGError(f"{where}{exc}") from None
    return g


def _hashable(x):
    return tuple(_hashable(v) for v in x) if isinstance(x, list) else x


def save_atg(g: nx.MultiDiGraph, path: str | os.PathLike) -> Path:
    from ..fileio import atomic_write_text

    return atomic_write_text(path, json.dumps(atg_to_json(g)))


def load_atg(path: str | os.PathLike) -> nx.MultiDiGraph:
    path = Path(path)
    try:
        text = path.read_text()
        data = json.loads(text, parse_constant=lambda c: float("nan"))
    except json.JSONDecodeError as exc:
        raise ATGError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise ATGError(f"{path}: nested deeper than Python's JSON reader can follow") from None
    except UnicodeDecodeError as exc:
        raise ATGError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return atg_from_json(data, str(path))

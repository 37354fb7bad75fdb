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


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _check_features(obj, node, aspect) -> None:
    if not isinstance(aspect, dict) or "key" not in aspect or "features" not in aspect:
        raise ATGError(f"ATG '{obj}' node {node!r}: field 'aspect' needs 'key' and 'features'")
    for i, f in enumerate(aspect["features"]):
        for fld in ("type", "id", "mean", "cov"):
            if fld not in f:
                raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} is missing field '{fld}'")
        mean = np.asarray(f["mean"], dtype=float) if all(_finite(v) for v in np.ravel(f["mean"])) else None
        if mean is None or mean.shape != (3,):
            raise ATGError(f"ATG '{obj}' node {node!r}: feature {i} field 'mean' = {f['mean']!r} "
                           "must be 3 finite numbers")
        try:
            cov = np.asarray(f["cov"], dtype=float)
        except (TypeError, ValueError):
            cov = None
        if cov is None or cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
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
        p, c = data["probability"], data["cost"]
        if not _finite(p) or not 0.0 <= float(p) <= 1.0:
            raise ATGError(f"ATG '{obj}' node {u!r} action '{data['action']}': field 'probability' = {p!r} "
                           "must be a number in [0, 1]")
        if not _finite(c) or float(c) < 0.0:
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


def atg_from_json(data: dict, source: str = "<json>") -> nx.MultiDiGraph:
    """Validate node-link JSON, then build the graph (a bad file builds nothing)."""
    where = f"{source}: "
    if not isinstance(data, dict):
        raise ATGError(f"{where}expected a JSON object (networkx node-link data)")
    obj = (data.get("graph") or {}).get("object")
    if not obj:
        raise ATGError(f"{where}missing field 'graph.object' (the object's name)")
    if not data.get("multigraph", False) or not data.get("directed", False):
        raise ATGError(f"{where}ATG '{obj}': must be a directed multigraph ('directed' and 'multigraph' true)")
    nodes = data.get("nodes")
    edges = data.get("edges", data.get("links"))
    if not isinstance(nodes, list) or not isinstance(edges, list):
        raise ATGError(f"{where}ATG '{obj}': fields 'nodes' and 'edges' must be lists")
    ids = set()
    for n in nodes:
        if "id" not in n:
            raise ATGError(f"{where}ATG '{obj}': a node is missing field 'id'")
        if "aspect" not in n:
            raise ATGError(f"{where}ATG '{obj}' node {n['id']!r}: missing field 'aspect'")
        ids.add(_hashable(n["id"]))
    for e in edges:
        for end in ("source", "target"):
            if end not in e:
                raise ATGError(f"{where}ATG '{obj}': an edge is missing field '{end}'")
            if _hashable(e[end]) not in ids:
                raise ATGError(f"{where}ATG '{obj}' node {e['source']!r}: edge to node {e[end]!r}, "
                               "which does not exist")
    data = json.loads(json.dumps(data))  # a private copy; lists for tuple-ish ids are made hashable below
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
    return atg_from_json(data, str(path))

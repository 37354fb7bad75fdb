"""Task partitions, information metrics and success tests (Sec. 4.3.3).

A task is a partition C of the aspect nodes, ``c(x)`` an integer per node, so that
``bel(c) = sum_{x in c} bel(x)`` is one ``numpy.bincount`` (linear time).  Builders:

* :func:`recognition` -- one cell per object (Sec. 4.3.3.2.1),
* :func:`localization` -- one cell per aspect node (Sec. 4.3.3.2.2),
* :func:`find` -- c1: every node of an object that has at least one node satisfying
  ``y(x)`` (Eq. 4.14-4.16),
* :func:`orient` -- c1: the nodes satisfying ``y(x)`` (Eq. 4.17-4.18).

Metrics: entropy (Eq. 4.10, natural log) and the KL divergence to a target
distribution (Eq. 4.11); :class:`WeightedTasks` is Eq. 7.1.  Success: Eq. 4.12 (every
hypothesis condensed: ``max_j bel(c_j) > beta``) and Eq. 4.13 (some hypothesis has
``bel(c_1) > beta``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compiled import CompiledModel

__all__ = ["TaskPartition", "recognition", "localization", "find", "orient", "entropy", "kl_divergence",
           "WeightedTasks", "faces_mask", "object_mask", "mask_from_predicate", "task_from_spec", "parse_faces",
           "TASK_KINDS", "DEFAULT_FACES"]

_TINY = 1e-300


def entropy(p: np.ndarray, axis: int = 0) -> np.ndarray:
    """Eq. 4.10: ``H = -sum p log p`` (nats), along ``axis``."""
    p = np.asarray(p, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log(np.maximum(p, _TINY)), 0.0)
    return -terms.sum(axis=axis)


def kl_divergence(target: np.ndarray, p: np.ndarray, axis: int = 0) -> np.ndarray:
    """Eq. 4.11: ``D_KL(T || bel) = sum T log(T / bel)``."""
    target = np.asarray(target, dtype=float)
    p = np.asarray(p, dtype=float)
    if axis == 0 and p.ndim == 2:
        target = target[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(target > 0, target * (np.log(np.maximum(target, _TINY)) - np.log(np.maximum(p, _TINY))), 0.0)
    return terms.sum(axis=axis)


@dataclass
class TaskPartition:
    name: str
    kind: str  # recognition | localization | find | orient
    cell_of_node: np.ndarray
    n_cells: int
    metric_name: str = "entropy"  # or "kl"
    target: np.ndarray | None = None  # T(c) for KL
    goal_cell: int | None = None  # the c_1 of find / orient
    offsets: np.ndarray | None = None  # cells are contiguous node ranges (recognition): faster sums

    def __post_init__(self):
        if self.metric_name not in ("entropy", "kl"):
            raise ValueError(f"task '{self.name}': metric must be 'entropy' or 'kl', got {self.metric_name!r}")
        if self.metric_name == "kl":
            if self.target is None:
                raise ValueError(f"task '{self.name}': the KL metric needs a target distribution T(c)")
            self.target = np.asarray(self.target, dtype=float)
            if self.target.shape != (self.n_cells,) or abs(self.target.sum() - 1) > 1e-9 or (self.target < 0).any():
                raise ValueError(f"task '{self.name}': target must be a distribution over its {self.n_cells} cells")

    def cell_belief(self, b: np.ndarray) -> np.ndarray:
        """``bel(c) = sum_{x in c} bel(x)`` for every cell."""
        if self.offsets is not None:
            return np.add.reduceat(b, self.offsets[:-1])
        return np.bincount(self.cell_of_node, weights=b, minlength=self.n_cells)

    def metric_of_cells(self, cells: np.ndarray) -> np.ndarray:
        """M over cell beliefs; ``cells`` may be (n_cells,) or (n_cells, k) for k beliefs."""
        if self.metric_name == "entropy":
            return entropy(cells, axis=0)
        return kl_divergence(self.target, cells, axis=0)

    def metric(self, b: np.ndarray) -> float:
        return float(self.metric_of_cells(self.cell_belief(b)))

    def succeeded(self, beliefs, beta: float = 0.95) -> bool:
        """Eq. 4.12 (recognition, localization) or Eq. 4.13 (find, orient) over hypotheses."""
        beliefs = list(beliefs.values()) if isinstance(beliefs, dict) else list(beliefs)
        if self.kind in ("recognition", "localization"):
            return all(self.cell_belief(b).max() > beta for b in beliefs)
        return any(self.cell_belief(b)[self.goal_cell] > beta for b in beliefs)


def recognition(model: CompiledModel, metric: str = "entropy") -> TaskPartition:
    return TaskPartition("recognition", "recognition", model.object_of_node.copy(), model.n_objects, metric,
                         offsets=np.asarray(model.node_offset))


def localization(model: CompiledModel, metric: str = "entropy") -> TaskPartition:
    return TaskPartition("localization", "localization", np.arange(model.n), model.n, metric)


def _two_cells(name, kind, c1_mask, metric):
    cells = np.asarray(c1_mask, dtype=bool).astype(np.int64)
    if not cells.any():
        raise ValueError(f"task '{name}': no aspect node satisfies the task (c_1 is empty)")
    target = np.array([0.0, 1.0]) if metric == "kl" else None
    return TaskPartition(name, kind, cells, 2, metric, target, goal_cell=1)


def find(model: CompiledModel, satisfies: np.ndarray, metric: str = "entropy", name: str = "find") -> TaskPartition:
    """Eq. 4.14-4.16: c1 holds every node of each object with a node where y(x) = 1."""
    satisfies = np.asarray(satisfies, dtype=bool)
    good_objects = np.zeros(model.n_objects, dtype=bool)
    good_objects[model.object_of_node[satisfies]] = True
    return _two_cells(name, "find", good_objects[model.object_of_node], metric)


def orient(model: CompiledModel, satisfies: np.ndarray, metric: str = "kl", name: str = "orient") -> TaskPartition:
    """Eq. 4.17-4.18: c1 holds the nodes where y(x) = 1 (KL to c1 by default, Sec. 4.3.3.2.4)."""
    return _two_cells(name, "orient", satisfies, metric)


class WeightedTasks:
    """Eq. 7.1: ``M = sum_i w_i M_i(c_i, T_i)`` over several partitions."""

    def __init__(self, tasks: list[tuple[float, TaskPartition]]):
        if not tasks:
            raise ValueError("WeightedTasks needs at least one (weight, task)")
        self.tasks = tasks

    def metric(self, b: np.ndarray) -> float:
        return float(sum(w * t.metric(b) for w, t in self.tasks))


def faces_mask(model: CompiledModel, **positions: int) -> np.ndarray:
    """ARcube nodes with the given tags at the named positions, e.g. ``top=4, bottom=2``."""
    table = model.node_table.get("faces")
    if table is None:
        raise ValueError("faces_mask needs an ARcube model set (node table 'faces')")
    names = model.node_table["positions"]
    mask = np.ones(model.n, dtype=bool)
    for pos, tag in positions.items():
        if pos not in names:
            raise ValueError(f"unknown position {pos!r}; positions: {names}")
        mask &= table[:, names.index(pos)] == tag
    return mask


def object_mask(model: CompiledModel, name: str) -> np.ndarray:
    mask = np.zeros(model.n, dtype=bool)
    mask[model.nodes_of(name)] = True
    return mask


def mask_from_predicate(model: CompiledModel, predicate) -> np.ndarray:
    """y(x) from ``predicate(attrs) -> bool`` on each ATG node's attributes (generic ATGs)."""
    if model.atgs is None:
        raise ValueError("mask_from_predicate needs a model compiled from ATG graphs")
    out = []
    for g, nodes in zip(model.atgs, model.node_ids):
        out += [bool(predicate(g.nodes[n])) for n in nodes]
    return np.array(out)


TASK_KINDS = ("recognition", "find-model", "find-features", "orient")
#: Sec. 5.4.2's find by features ('1' front, '4' top, '2' bottom) and an orient to '4' top, '1' front
DEFAULT_FACES = {"find-features": {"front": 1, "top": 4, "bottom": 2}, "orient": {"front": 1, "top": 4}}


def parse_faces(text: str) -> dict[str, int]:
    """``"front=1,top=4"`` -> ``{"front": 1, "top": 4}`` (the positions of :func:`faces_mask`)."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        pos, eq, tag = part.partition("=")
        if not eq or not tag.strip().lstrip("-").isdigit():
            raise ValueError(f"faces {text!r}: {part!r} must be POSITION=TAG, e.g. front=1,top=4")
        out[pos.strip()] = int(tag)
    if not out:
        raise ValueError(f"faces {text!r}: name at least one POSITION=TAG")
    return out


def task_from_spec(model: CompiledModel, kind: str, target: str | None = None,
                   faces: dict[str, int] | None = None) -> TaskPartition:
    """The task partitions of Sec. 5.4 by name: ``recognition``; ``find-model`` (is it ``target``?
    Eq. 4.14-4.16 with y(x) = 1 on the target's nodes); ``find-features`` (an object that can show
    ``faces``); ``orient`` (bring it to ``faces``, Eq. 4.17-4.18)."""
    if kind == "recognition":
        return recognition(model)
    if kind == "find-model":
        if target is None or target not in model.objects:
            raise ValueError(f"task find-model: target {target!r} is not a model of the set")
        return find(model, object_mask(model, target), name=f"find {target}")
    if kind in ("find-features", "orient"):
        faces = dict(DEFAULT_FACES[kind] if faces is None else faces)
        label = " ".join(f"'{t}' {p}" for p, t in faces.items())
        mask = faces_mask(model, **faces)
        return (find(model, mask, name=f"find {label}") if kind == "find-features"
                else orient(model, mask, name=f"orient {label}"))
    raise ValueError(f"unknown task {kind!r}; choose one of {', '.join(TASK_KINDS)}")

"""The compiled planning model: a set of ATGs as arrays (Sec. 4.2.3).

State space ``X`` = every aspect node of every known ATG, laid out object by object.
Objects whose ATGs have identical transition structure (same node count and the same
per-action matrices: e.g. all uniformly weighted ARcubes) form one *class* and share
one ``(n_actions, n, n)`` block of row-stochastic matrices; a process update (Eq. 4.6)
is then one batched product per class, ``b[class].reshape(k, n) @ T[class][a]``, and no
dense ``|X| x |X|`` matrix is ever stored.

Observations are aspects (Sec. 4.2.3.3).  With ``eps`` the probability of seeing the
wrong aspect, ``p(z | x) = 1 - eps`` if ``z`` is ``x``'s aspect and ``eps / (|Z| - 1)``
for each other aspect of the model set.  A measured confusion matrix (``confusion``, rows the
true aspect, columns the reported one; :mod:`ubot.belief.observation_model` reads it from the
perception benchmark's file) replaces it in the belief update; planners that use the
two-number form (``p_match``, ``p_other``: the ABP's grouped expectation) then take its
mass-weighted mean diagonal and spread the rest evenly.

An action that an ATG does not offer at a node leaves that node where it is (identity
row), so every action label of the set is defined everywhere.

Aspect families (:attr:`CompiledModel.families`): within a class, the objects whose aspects
split their ``size`` nodes into the same blocks (nodes of one block share an aspect, nodes
of different blocks do not).  An object's likelihood ``p(z | x)`` is then constant on each
block, and only *which* aspect each block shows differs between the family's objects.  All
ARcubes of a mass class form one family of 20 blocks: an aspect is fixed by the edge (two
square nodes) or the corner (three diagonal nodes) facing the robot, whatever the tags.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .atg import ATGError, action_table, validate_atg

__all__ = ["BlockClass", "AspectFamily", "FamilyShape", "CompiledModel", "compile_atgs"]


@dataclass
class BlockClass:
    start: int  # first node index of the class in X
    count: int  # number of objects
    size: int  # aspect nodes per object
    blocks: np.ndarray  # (n_actions, size, size), rows sum to 1
    available: np.ndarray  # (n_actions, size) bool
    cost: np.ndarray  # (n_actions, size) expected cost [s]

    @property
    def stop(self) -> int:
        return self.start + self.count * self.size


@dataclass
class AspectFamily:
    """Objects of one class whose aspects partition their nodes into the same blocks."""

    cls: int  # index into CompiledModel.classes
    members: np.ndarray  # (k,) object positions within the class, ascending
    block_of_node: np.ndarray  # (size,) local node -> block index in 0..n_blocks-1
    labels: np.ndarray  # (k, n_blocks) the aspect index that each member shows on each block

    @property
    def n_blocks(self) -> int:
        return self.labels.shape[1]

    @cached_property
    def indicator(self) -> np.ndarray:
        """(size, n_blocks): 1 where a node lies in a block."""
        G = np.zeros((len(self.block_of_node), self.n_blocks))
        G[np.arange(len(self.block_of_node)), self.block_of_node] = 1.0
        return G


@dataclass
class FamilyShape:
    """Aspect families with one node count and one block partition (all ARcubes: one shape),
    laid out for the ABP's structured kernel (:mod:`ubot.belief.abp`)."""

    size: int
    G: np.ndarray  # (size, n_blocks) block indicator
    T: list  # per family: (size, n_actions * size), the class's action matrices side by side
    TG: list  # per family: (size, n_blocks * n_actions), column (g, a) = T_a @ G[:, g]
    start: int | None  # first node when the objects are contiguous in X, in family order ...
    nodes: np.ndarray | None  # ... else (k, size) their nodes
    family: np.ndarray  # (k,) family of each object (0..len(T) - 1)
    labels: np.ndarray  # (k, n_blocks) aspect shown on each block
    static: object  # scipy.sparse (n_aspects, len(T) * n_blocks): members per (aspect; family, block)

    @property
    def n_blocks(self) -> int:
        return self.G.shape[1]


@dataclass
class CompiledModel:
    objects: list[str]
    node_offset: np.ndarray  # (n_objects + 1,)
    aspect_keys: list[str]
    aspect_of_node: np.ndarray  # (|X|,)
    actions: list[str]
    classes: list[BlockClass]
    eps: float = 0.01
    node_ids: list | None = None  # per object, the ATG node ids in layout order
    node_table: dict = field(default_factory=dict)  # vectorised node attributes, e.g. "faces"
    class_of_object: np.ndarray | None = None
    atgs: list | None = None
    confusion: np.ndarray | None = None  # (|Z|, |Z|) P(z | true aspect), or None: the eps model

    def __post_init__(self):
        self.n = int(self.node_offset[-1])
        self.object_of_node = np.repeat(np.arange(len(self.objects)), np.diff(self.node_offset))
        self._aspect_index = {k: i for i, k in enumerate(self.aspect_keys)}
        self._action_index = {a: i for i, a in enumerate(self.actions)}
        self._object_index = {o: i for i, o in enumerate(self.objects)}
        if not 0.0 <= self.eps < 1.0:
            raise ValueError(f"observation noise eps = {self.eps} must be in [0, 1)")
        nz = len(self.aspect_keys)
        self.p_match = 1.0 - self.eps if nz > 1 else 1.0
        self.p_other = self.eps / (nz - 1) if nz > 1 else 0.0
        if self.confusion is not None:
            self.set_confusion(self.confusion)
        # nodes grouped by aspect: nodes_with_aspect(z) without scanning X
        small = self.aspect_of_node.astype(np.int16) if nz < 2**15 else self.aspect_of_node  # radix sort
        self._by_aspect = np.argsort(small, kind="stable")
        self._aspect_start = np.searchsorted(self.aspect_of_node[self._by_aspect], np.arange(nz + 1))

    # ------------------------------------------------- per-node tables (built on first use)
    @cached_property
    def cost_of(self) -> np.ndarray:
        """(n_actions, |X|) expected cost [s] of each action at each node."""
        cost = np.zeros((len(self.actions), self.n))
        for c in self.classes:
            cost[:, c.start:c.stop] = np.tile(c.cost, (1, c.count))
        return cost

    @cached_property
    def available(self) -> np.ndarray:
        """(n_actions, |X|) whether the node's ATG offers the action."""
        avail = np.zeros((len(self.actions), self.n), dtype=bool)
        for c in self.classes:
            avail[:, c.start:c.stop] = np.tile(c.available, (1, c.count))
        return avail

    @cached_property
    def families(self) -> list[AspectFamily]:
        """The aspect families of every class (see the module docstring), class by class."""
        out = []
        for ci, c in enumerate(self.classes):
            asp = self.aspect_of_node[c.start:c.stop].reshape(c.count, c.size)
            left = np.arange(c.count)
            while len(left):
                # the partition of the first remaining object: block of each node, first node of each block
                row = asp[left[0]]
                heads, block_of_node = np.unique(row, return_index=True, return_inverse=True)[1:]
                block_of_node = block_of_node.ravel()
                order = np.argsort(heads)  # blocks numbered by their first node
                heads, block_of_node = heads[order], np.argsort(order)[block_of_node]
                # the remaining objects with the same partition: equal within each block, distinct between blocks
                sub = asp[left]
                labels = sub[:, heads]
                same = (sub == labels[:, block_of_node]).all(axis=1)
                ordered = np.sort(labels, axis=1)
                same &= (ordered[:, 1:] != ordered[:, :-1]).all(axis=1)
                out.append(AspectFamily(ci, left[same], block_of_node.astype(np.int64), labels[same]))
                left = left[~same]
        return out

    @cached_property
    def family_shapes(self) -> list[FamilyShape]:
        """The families grouped by node count and block partition (see :class:`FamilyShape`)."""
        from scipy.sparse import csr_matrix, hstack

        grouped: dict = {}
        for f in self.families:
            grouped.setdefault((len(f.block_of_node), f.block_of_node.tobytes()), []).append(f)
        out = []
        for (size, _), fams in grouped.items():
            first_node = np.concatenate([self.classes[f.cls].start + size * f.members for f in fams])
            T, TG, counts = [], [], []
            for f in fams:
                c = self.classes[f.cls]
                T.append(np.ascontiguousarray(c.blocks.transpose(1, 0, 2).reshape(size, -1)))
                TG.append(np.ascontiguousarray((c.blocks @ f.indicator).transpose(1, 2, 0).reshape(size, -1)))
                g = np.broadcast_to(np.arange(f.n_blocks), f.labels.shape)
                counts.append(csr_matrix((np.ones(f.labels.size), (f.labels.ravel(), g.ravel())),
                                         shape=(len(self.aspect_keys), f.n_blocks)))
            contiguous = bool(np.array_equal(first_node, first_node[0] + size * np.arange(len(first_node))))
            out.append(FamilyShape(size, fams[0].indicator, T, TG, int(first_node[0]) if contiguous else None,
                                   None if contiguous else first_node[:, None] + np.arange(size),
                                   np.repeat(np.arange(len(fams)), [len(f.members) for f in fams]),
                                   np.concatenate([f.labels for f in fams]), hstack(counts, format="csr")))
        return out

    # --------------------------------------------------------------- lookup
    @property
    def n_objects(self) -> int:
        return len(self.objects)

    def aspect_index(self, key: str) -> int:
        try:
            return self._aspect_index[key]
        except KeyError:
            raise KeyError(f"observation {key!r} is not an aspect of any model in the set") from None

    def action_index(self, action: str) -> int:
        try:
            return self._action_index[action]
        except KeyError:
            raise KeyError(f"unknown action {action!r}; the model set has {self.actions}") from None

    def object_index(self, name: str) -> int:
        try:
            return self._object_index[name]
        except KeyError:
            raise KeyError(f"unknown object {name!r}") from None

    def nodes_of(self, obj: int | str) -> slice:
        i = self.object_index(obj) if isinstance(obj, str) else int(obj)
        return slice(int(self.node_offset[i]), int(self.node_offset[i + 1]))

    def node_index(self, obj: int | str, node) -> int:
        """Index in X of ATG node ``node`` of object ``obj``."""
        i = self.object_index(obj) if isinstance(obj, str) else int(obj)
        if self.node_ids is None:
            return int(self.node_offset[i]) + int(node)
        return int(self.node_offset[i]) + self.node_ids[i].index(node)

    # --------------------------------------------------------------- models
    def predict(self, b: np.ndarray, action: int) -> np.ndarray:
        """Process update, Eq. 4.6: ``bel_bar(x') = sum_x p(x' | x, a) bel(x)``."""
        out = np.empty_like(b)
        for c in self.classes:
            block = b[c.start:c.stop].reshape(c.count, c.size)
            out[c.start:c.stop] = (block @ c.blocks[action]).ravel()
        return out

    def nodes_with_aspect(self, z: int) -> np.ndarray:
        return self._by_aspect[self._aspect_start[z]:self._aspect_start[z + 1]]

    def set_confusion(self, confusion: np.ndarray) -> None:
        """Use a measured ``P(z | true aspect)`` (rows sum to one) as the observation model."""
        nz = len(self.aspect_keys)
        c = np.asarray(confusion, dtype=float)
        if c.shape != (nz, nz) or not np.all(np.isfinite(c)) or (c < 0).any():
            raise ValueError(f"confusion matrix of shape {c.shape}: a finite non-negative ({nz}, {nz}) matrix is needed")
        bad = np.nonzero(np.abs(c.sum(axis=1) - 1.0) > 1e-9)[0]
        if bad.size:
            raise ValueError(f"confusion row {self.aspect_keys[bad[0]]!r} sums to {c[bad[0]].sum():.6g}, not 1")
        self.confusion = c
        weight = np.bincount(self.aspect_of_node, minlength=nz).astype(float)
        self.p_match = float(weight @ np.diag(c) / weight.sum())
        self.p_other = (1.0 - self.p_match) / (nz - 1) if nz > 1 else 0.0

    def likelihood(self, z: int) -> np.ndarray:
        """``p(z | x)`` for every aspect node (the observation model above)."""
        if self.confusion is not None:
            return self.confusion[self.aspect_of_node, int(z)]
        lik = np.full(self.n, self.p_other)
        lik[self.nodes_with_aspect(z)] = self.p_match
        return lik

    def transition_row(self, x: int, action: int) -> np.ndarray:
        """Outcome distribution ``p(. | x, a)`` over X (for simulation)."""
        e = np.zeros(self.n)
        e[x] = 1.0
        return self.predict(e, action)

    def expected_cost(self, b: np.ndarray, action: int) -> float:
        return float(self.cost_of[action] @ b)

    def transition_matrix(self, action: int):
        """The whole ``|X| x |X|`` matrix as ``scipy.sparse`` (block diagonal), for solvers."""
        from scipy.sparse import block_diag, kron, identity

        return block_diag([kron(identity(c.count), c.blocks[action]) for c in self.classes], format="csr")


def compile_atgs(atgs, eps: float = 0.01) -> CompiledModel:
    """Compile validated ATGs (``networkx.MultiDiGraph``s) into a :class:`CompiledModel`."""
    atgs = list(atgs)
    if not atgs:
        raise ATGError("compile_atgs: no ATGs given")
    names = []
    for g in atgs:
        validate_atg(g)
        names.append(g.graph["object"])
    if len(set(names)) != len(names):
        raise ATGError(f"compile_atgs: duplicate object names {sorted(n for n in names if names.count(n) > 1)}")
    actions = sorted({d["action"] for g in atgs for _, _, d in g.edges(data=True)})
    a_index = {a: i for i, a in enumerate(actions)}
    per_object = []
    for g in atgs:
        nodes = list(g.nodes)
        index = {n: i for i, n in enumerate(nodes)}
        k = len(nodes)
        blocks = np.tile(np.eye(k), (len(actions), 1, 1))
        available = np.zeros((len(actions), k), dtype=bool)
        cost = np.zeros((len(actions), k))
        for u, acts in action_table(g).items():
            i = index[u]
            for a, outcomes in acts.items():
                j = a_index[a]
                blocks[j, i] = 0.0
                for v, p, c, _, _ in outcomes:
                    blocks[j, i, index[v]] += p
                available[j, i] = True
                cost[j, i] = outcomes[0][2]
        key = (k, blocks.tobytes(), available.tobytes(), cost.tobytes())
        per_object.append((key, g, nodes, blocks, available, cost))
    # group identical structures into classes; objects of a class are laid out together
    order: dict = {}
    for item in per_object:
        order.setdefault(item[0], []).append(item)
    objects, offsets, node_ids, aspect_keys, classes, cls_of, ordered = [], [0], [], {}, [], [], []
    aspects_per_node = []
    for ci, (key, items) in enumerate(order.items()):
        start = offsets[-1]
        _, _, _, blocks, available, cost = items[0]
        classes.append(BlockClass(start, len(items), blocks.shape[1], blocks, available, cost))
        for _, g, nodes, *_ in items:
            objects.append(g.graph["object"])
            node_ids.append(nodes)
            offsets.append(offsets[-1] + len(nodes))
            cls_of.append(ci)
            ordered.append(g)
            for n in nodes:
                k = g.nodes[n]["aspect"]["key"]
                aspects_per_node.append(aspect_keys.setdefault(k, len(aspect_keys)))
    return CompiledModel(objects, np.array(offsets), list(aspect_keys), np.array(aspects_per_node), actions,
                         classes, eps=eps, node_ids=node_ids, class_of_object=np.array(cls_of), atgs=ordered)

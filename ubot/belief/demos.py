"""The Sec. 5.4 demonstrations as belief roll-outs (Fig. 5.7-5.9, 5.12).

Each returns a :class:`Rollout`: the actions taken and, after every step, the belief
over the task's cells and over objects, ready for :func:`plot_rollout`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .abp import AbpConfig, ActiveBeliefPlanner
from .arcube import compile_arcube_set, make_model_set, named_model_set
from .belief import object_belief, observation_update, uniform_prior
from .episode import run_episode
from .sim import AtgSimulator
from .tasks import faces_mask, find, object_mask, orient, recognition

__all__ = ["Rollout", "rollout", "recognize_demo", "find_model_demo", "find_features_demo", "orient_demo",
           "structure_copy_demo", "plot_rollout"]


@dataclass
class Rollout:
    title: str
    actions: list = field(default_factory=list)
    cells: list = field(default_factory=list)  # bel(c) after each step (step 0: first observation)
    objects: list = field(default_factory=list)  # bel(o) after each step
    cell_names: list = field(default_factory=list)
    object_names: list = field(default_factory=list)
    succeeded: bool = False
    true_object: str = ""


def rollout(model, task, true_object: str, start_node: int, seed: int = 0, max_actions: int = 20, beta: float = 0.95,
            config: AbpConfig = AbpConfig(), title: str = "", cell_names=None) -> Rollout:
    rng = np.random.default_rng(seed)
    sim = AtgSimulator(model, true_object, start_node, rng)
    planner = ActiveBeliefPlanner(model, task, config)
    b = observation_update(model, uniform_prior(model), sim.observe())
    out = Rollout(title, cell_names=cell_names or [f"c{i}" for i in range(task.n_cells)],
                  object_names=list(model.objects), true_object=true_object)
    log = run_episode(model, planner, sim, b, max_actions, stop=lambda b: task.succeeded([b], beta))
    out.cells = [task.cell_belief(b) for b in log.beliefs]
    out.objects = [object_belief(model, b) for b in log.beliefs]
    out.actions = [d.action for d in log.decisions]
    out.succeeded = task.succeeded([log.final], beta)
    return out


def _affording(m, mask, preferred: str) -> str:
    """``preferred`` if it has a node satisfying ``mask``, else the next object (by index) that does."""
    start = m.object_index(preferred)
    for k in range(m.n_objects):
        i = (start + k) % m.n_objects
        if mask[m.nodes_of(i)].any():
            return m.objects[i]
    raise ValueError("no object of the set satisfies the task")


def _set30(seed):
    return compile_arcube_set(named_model_set(30, seed=seed))


def recognize_demo(seed: int = 0, true_object: str = "o_24") -> Rollout:
    """Sec. 5.4.1: identify an unknown object (it is o_24)."""
    m = _set30(seed)
    return rollout(m, recognition(m), true_object, 5, seed, title=f"recognize ({true_object})",
                   cell_names=list(m.objects))


def find_model_demo(seed: int = 0, target: str = "o_24") -> Rollout:
    """Sec. 5.4.2: is the object in front of the robot model o_24?"""
    m = _set30(seed)
    return rollout(m, find(m, object_mask(m, target), name=f"find {target}"), target, 5, seed,
                   title=f"find by model ({target})", cell_names=[f"not {target}", target])


def find_features_demo(seed: int = 0, true_object: str = "o_24") -> Rollout:
    """Sec. 5.4.2: an object that can show '1' in front, '4' on top and '2' at the bottom."""
    m = _set30(seed)
    mask = faces_mask(m, front=1, top=4, bottom=2)
    true_object = _affording(m, mask, true_object)
    return rollout(m, find(m, mask, name="find 1-front 4-top 2-bottom"), true_object, 5, seed,
                   title="find by features ('1' front, '4' top, '2' bottom)", cell_names=["unsuitable", "suitable"])


def orient_demo(seed: int = 0, true_object: str = "o_24") -> Rollout:
    """An orient task (Eq. 4.17-4.18, KL to c1): bring '4' to the top and '1' to the front."""
    m = _set30(seed)
    mask = faces_mask(m, front=1, top=4)
    obj = _affording(m, mask, true_object)
    return rollout(m, orient(m, mask, name="orient 4-top 1-front"), obj, 5, seed, max_actions=25,
                   title=f"orient ({obj}: '4' top, '1' front)", cell_names=["other", "4 top, 1 front"])


def structure_copy_demo(seed: int = 0, specs=((0, 4), (5, 3)), n_models: int = 14, scene: int = 4,
                        beta: float = 0.95, max_actions: int = 30) -> dict:
    """Sec. 5.4.3: for each (front, top) tag pair of the template, *find* a suitable cube
    among the scene's hypotheses, *orient* it, pick and place it (removing it from the scene).
    Returns per spec the chosen hypothesis, actions per phase and the belief traces."""
    rng = np.random.default_rng(seed)
    cubes = make_model_set(n_models, 0, seed=seed)
    m = compile_arcube_set(cubes)
    sims = {h: AtgSimulator(m, int(o), int(s), rng)
            for h, (o, s) in enumerate(zip(rng.choice(m.n_objects, scene, replace=False), rng.integers(0, 48, scene)))}
    beliefs = {h: observation_update(m, uniform_prior(m), sim.observe()) for h, sim in sims.items()}
    results = []
    for front, top in specs:
        mask = faces_mask(m, front=front, top=top)
        phase = {"spec": f"'{front}' front, '{top}' top", "affording_models": int(len({int(o) for o in
                                                                                      m.object_of_node[mask]}))}
        # find: over every hypothesis still in the scene
        task = find(m, mask)
        log = run_episode(m, ActiveBeliefPlanner(m, task), sims, beliefs, max_actions,
                          stop=lambda bs: task.succeeded(bs, beta))
        beliefs = log.final
        trace = [{h: task.cell_belief(b)[1] for h, b in bs.items()} for bs in log.beliefs[1:]]
        h = max(beliefs, key=lambda k: task.cell_belief(beliefs[k])[1])
        phase.update(find_actions=log.actions, hypothesis=h, find_trace=trace)
        # orient the chosen cube
        task = orient(m, mask)
        planner = ActiveBeliefPlanner(m, task, AbpConfig(depth="auto", max_depth=2, time_budget=0.5))
        log = run_episode(m, planner, sims[h], beliefs[h], max_actions, stop=lambda b: task.succeeded([b], beta))
        beliefs[h] = log.final
        trace = [task.cell_belief(b)[1] for b in log.beliefs[1:]]
        truly = bool(mask[sims[h].x])
        phase.update(orient_actions=log.actions, orient_trace=trace, oriented=truly)
        results.append(phase)
        del beliefs[h]  # picked and placed in the staging area
        del sims[h]
    return {"phases": results, "models": n_models, "scene": scene}


def plot_rollout(r: Rollout, axes=None, top_objects: int = 6):
    """Belief over the task cells (left) and over objects (right) against the step."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(11, 3.2))
    cells = np.array(r.cells)
    steps = np.arange(len(cells))
    if cells.shape[1] <= 8:
        for j in range(cells.shape[1]):
            axes[0].plot(steps, cells[:, j], marker="o", label=r.cell_names[j])
        axes[0].legend(fontsize=7)
    else:
        axes[0].plot(steps, cells.max(axis=1), marker="o", label="max cell")
        axes[0].legend(fontsize=7)
    axes[0].set_title(r.title, fontsize=9)
    axes[0].set_xlabel("action")
    axes[0].set_ylabel("bel(c)")
    axes[0].set_ylim(0, 1.02)
    objs = np.array(r.objects)
    best = np.argsort(-objs[-1])[:top_objects]
    for j in best:
        axes[1].plot(steps, objs[:, j], marker=".", label=r.object_names[j])
    axes[1].set_xlabel("action")
    axes[1].set_ylabel("bel(o)")
    axes[1].set_ylim(0, 1.02)
    axes[1].legend(fontsize=7, ncol=2)
    for k, a in enumerate(r.actions):
        axes[0].annotate(a, (k + 0.5, 0.02), fontsize=6, rotation=90, ha="center")
    return axes

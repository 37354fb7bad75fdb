"""The Bayes filter over aspect nodes (Sec. 4.3.1-4.3.2).

* process update, Eq. 4.6:  ``bel_bar(x_{t+1}) = sum_x p(x_{t+1} | x_t, a_t) bel(x_t)``
* observation update, Eq. 4.7:  ``bel(x_{t+1}) = eta p(z_{t+1} | x) bel_bar(x_{t+1})``
* one belief per spatial hypothesis h_k, Eq. 4.8-4.9 (:class:`HypothesisBeliefs`).

Beliefs are numpy vectors over the compiled model's X.  Every function returns a new
array and checks its input: a belief must be finite, non-negative and sum to one.
An observation that every node gives probability zero raises
:class:`ZeroLikelihoodError`, or (``on_zero="reset"``) returns the prior with a warning.
"""

from __future__ import annotations

import warnings

import numpy as np

from .compiled import CompiledModel

__all__ = ["ZeroLikelihoodError", "BeliefError", "UnknownNameError", "uniform_prior", "check_belief", "process_update",
           "observation_update", "bayes_update", "HypothesisBeliefs", "object_belief"]

SUM_TOL = 1e-9


class BeliefError(ValueError):
    """A belief vector is not a probability distribution."""


class ZeroLikelihoodError(BeliefError):
    """No aspect node explains the observation: the Bayes normaliser is zero."""


class UnknownNameError(BeliefError, KeyError):
    """An action or observation name the model set does not have (still a ``KeyError``
    for callers that look names up)."""

    __str__ = BaseException.__str__


def uniform_prior(model: CompiledModel) -> np.ndarray:
    return np.full(model.n, 1.0 / model.n)


def check_belief(b: np.ndarray, n: int | None = None, what: str = "belief") -> np.ndarray:
    b = np.asarray(b, dtype=float)
    if n is not None and b.shape != (n,):
        raise BeliefError(f"{what} has shape {b.shape}, expected ({n},)")
    if not np.all(np.isfinite(b)):
        raise BeliefError(f"{what} contains NaN or infinity")
    if np.any(b < 0):
        raise BeliefError(f"{what} has negative entries (min {b.min():.3g})")
    total = b.sum()
    if abs(total - 1.0) > 1e-6:
        raise BeliefError(f"{what} sums to {total:.12g}, not 1")
    return b


ON_ZERO_MODES = ("raise", "reset")


def _action_index(model: CompiledModel, action) -> int:
    """An action name or an index 0..|A|-1 (no negative indexing, no floats, no booleans)."""
    if isinstance(action, str):
        try:
            return model.action_index(action)
        except KeyError:
            raise UnknownNameError(f"unknown action {action!r}; the model set has {model.actions}") from None
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise BeliefError(f"action {action!r} must be an action name or an integer index, "
                          f"not {type(action).__name__}")
    if not 0 <= action < len(model.actions):
        raise BeliefError(f"action index {action} is out of range 0..{len(model.actions) - 1}")
    return int(action)


def _observation_index(model: CompiledModel, z) -> int:
    if isinstance(z, str):
        try:
            return model.aspect_index(z)
        except KeyError:
            raise UnknownNameError(f"observation {z!r} is not an aspect of any model in the set") from None
    if isinstance(z, (bool, np.bool_)) or not isinstance(z, (int, np.integer)):
        raise BeliefError(f"observation {z!r} must be an aspect key or an integer index, not {type(z).__name__}")
    if not 0 <= z < len(model.aspect_keys):
        raise ZeroLikelihoodError(f"observation index {z} is not an aspect of the model set")
    return int(z)


def process_update(model: CompiledModel, b: np.ndarray, action: int | str) -> np.ndarray:
    """Eq. 4.6 (Eq. 4.8 per hypothesis)."""
    a = _action_index(model, action)
    out = model.predict(check_belief(b, model.n), a)
    return out / out.sum()  # rows are stochastic: this only removes round-off


def observation_update(model: CompiledModel, b_bar: np.ndarray, z: int | str, on_zero: str = "raise",
                       prior: np.ndarray | None = None) -> np.ndarray:
    """Eq. 4.7 (Eq. 4.9 per hypothesis): ``eta p(z | x) bel_bar(x)``."""
    if on_zero not in ON_ZERO_MODES:
        raise BeliefError(f"on_zero = {on_zero!r}; choose one of {ON_ZERO_MODES}")
    zi = _observation_index(model, z)
    post = model.likelihood(zi) * check_belief(b_bar, model.n, "predicted belief")
    eta = post.sum()
    if not eta > 0.0:
        message = (f"observation '{model.aspect_keys[zi]}' has probability zero under every aspect node "
                   "with belief")
        if on_zero == "reset":
            warnings.warn(message + "; belief reset to the prior", RuntimeWarning, stacklevel=2)
            return uniform_prior(model) if prior is None else check_belief(prior, model.n, "prior").copy()
        raise ZeroLikelihoodError(message)
    return post / eta


def bayes_update(model: CompiledModel, b: np.ndarray, action, z, **kw) -> np.ndarray:
    """Process then observation update."""
    return observation_update(model, process_update(model, b, action), z, **kw)


def object_belief(model: CompiledModel, b: np.ndarray) -> np.ndarray:
    """Marginal belief over objects: the sum over each object's aspect nodes."""
    return np.add.reduceat(b, model.node_offset[:-1])


class HypothesisBeliefs:
    """One belief over X per spatial hypothesis h_k (Sec. 4.3.2); updates return new objects."""

    def __init__(self, model: CompiledModel, beliefs: dict):
        self.model = model
        self.beliefs = {h: check_belief(b, model.n, f"belief of hypothesis {h!r}") for h, b in beliefs.items()}

    @classmethod
    def uniform(cls, model: CompiledModel, hypotheses) -> "HypothesisBeliefs":
        return cls(model, {h: uniform_prior(model) for h in hypotheses})

    def __getitem__(self, h) -> np.ndarray:
        return self.beliefs[h]

    def __iter__(self):
        return iter(self.beliefs)

    def update(self, h, action, z, **kw) -> "HypothesisBeliefs":
        """Eq. 4.8-4.9 for hypothesis ``h``; the others are unchanged."""
        new = dict(self.beliefs)
        new[h] = bayes_update(self.model, self.beliefs[h], action, z, **kw)
        return HypothesisBeliefs(self.model, new)

    def observe(self, h, z, **kw) -> "HypothesisBeliefs":
        new = dict(self.beliefs)
        new[h] = observation_update(self.model, self.beliefs[h], z, **kw)
        return HypothesisBeliefs(self.model, new)

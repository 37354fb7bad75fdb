"""Linear model-predictive control on Drake's ``MathematicalProgram``.

Drake removed its ``LinearModelPredictiveController`` in 2024; :class:`CondensedLinearMpc`
is this project's replacement, built once and updated per step.
"""

from .linear_mpc import CondensedLinearMpc, MpcSolution

__all__ = ["CondensedLinearMpc", "MpcSolution"]

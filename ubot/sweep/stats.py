"""Confidence intervals for the sweep figures: Wilson for proportions, a percentile
bootstrap for means, and the force at 50% survival from a logistic fit with a
profile-likelihood interval (which stays honest when the data separate perfectly:
the interval is then the gap between the last force always survived and the first
never survived, not a spurious point)."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import expit
from scipy.stats import chi2, norm

__all__ = ["wilson", "bootstrap_mean", "logistic_f50", "LogisticFit"]


def wilson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials."""
    if n <= 0:
        raise ValueError(f"wilson: n = {n} trials; need at least one")
    if not 0 <= k <= n:
        raise ValueError(f"wilson: k = {k} successes outside [0, n = {n}]")
    z = norm.ppf(0.5 + level / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_mean(x, level: float = 0.95, n_boot: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """(mean, lo, hi): percentile bootstrap of the mean, seeded (the plot is reproducible)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("bootstrap_mean: no values")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    a = (1 - level) / 2
    return float(x.mean()), float(np.quantile(means, a)), float(np.quantile(means, 1 - a))


class LogisticFit:
    """P(survive | F) = 1 / (1 + exp((F - f50) / scale)), fitted by maximum likelihood."""

    def __init__(self, f50: float, scale: float, lo: float, hi: float, loglik: float, n: int):
        self.f50, self.scale, self.lo, self.hi, self.loglik, self.n = f50, scale, lo, hi, loglik, n

    def __call__(self, force):
        return expit(-(np.asarray(force, dtype=float) - self.f50) / self.scale)

    def __repr__(self) -> str:
        return f"LogisticFit(f50={self.f50:.1f}, 95% CI [{self.lo:.1f}, {self.hi:.1f}], scale={self.scale:.3g}, n={self.n})"


def _loglik(x, y, f50, scale):
    z = -(x - f50) / scale
    # log sigmoid(z) for survivors, log sigmoid(-z) for falls, computed stably
    return float(-np.sum(np.logaddexp(0.0, np.where(y, -z, z))))


def logistic_f50(force, survived, level: float = 0.95, grid: int = 401) -> LogisticFit:
    """Fit the decreasing logistic; the interval is every f50 whose profile log-likelihood
    (maximised over the scale) is within chi2(1, level) / 2 of the best.  When the data
    separate (all survive below some force, none above), the likelihood is flat over the
    gap and the estimate is its middle."""
    x = np.asarray(force, dtype=float)
    y = np.asarray(survived, dtype=bool)
    if x.size < 2 or x.size != y.size:
        raise ValueError(f"logistic_f50: need >= 2 paired trials (got {x.size} forces, {y.size} outcomes)")
    span = float(x.max() - x.min())
    if span <= 0:
        raise ValueError("logistic_f50: every trial has the same force; sweep a range of forces")
    log_s_lo, log_s_hi = math.log(span * 1e-4), math.log(span * 10)

    def profile(f50):
        res = minimize_scalar(lambda ls: -_loglik(x, y, f50, math.exp(ls)), bounds=(log_s_lo, log_s_hi),
                              method="bounded", options={"xatol": 1e-4})
        return -res.fun, math.exp(res.x)

    lo_f, hi_f = x.min() - 0.5 * span, x.max() + 0.5 * span
    f_grid = np.linspace(lo_f, hi_f, grid)
    prof = np.array([profile(f)[0] for f in f_grid])
    k = int(np.argmax(prof))
    best = minimize_scalar(lambda f: -profile(f)[0], bounds=(f_grid[max(k - 1, 0)], f_grid[min(k + 1, grid - 1)]),
                           method="bounded", options={"xatol": 1e-3})
    f50 = float(best.x)
    ll, scale = profile(f50)
    flat = f_grid[prof >= max(ll, prof[k]) - 1e-6]
    if flat.size >= 3:  # separated data: every f50 in the gap fits perfectly; report its middle
        f50 = float(0.5 * (flat.min() + flat.max()))
        ll, scale = profile(f50)
    inside = f_grid[prof >= ll - chi2.ppf(level, 1) / 2]
    return LogisticFit(f50, scale, float(min(inside.min(), f50)), float(max(inside.max(), f50)), ll, int(x.size))

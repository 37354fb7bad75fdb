"""Measured observation models: the confusion P(z | true aspect) as a file (Sec. 4.2.3.3).

The compiled model's default observation model is analytic: the node's own aspect with
probability 1 - eps, any other with eps / (|Z| - 1).  The perception benchmark measures
instead how often the camera pipeline reports each aspect for each true aspect.  The file
(JSON, ``"format": "ubot-observation-model/1"``) holds the aspect keys, the count matrix
``counts[true][reported]`` (its last column counts "no aspect") and the pseudo-count alpha of
a Dirichlet prior centred on the eps model:

    P(z | a) = (counts[a, z] + alpha * prior(z | a)) / (sum_z' counts[a, z'] + alpha),

"no aspect" excluded (a view without an aspect gives no belief update).  Aspects of a model
set that the file does not cover keep the prior row; reported aspects outside the set are
dropped and the row renormalised.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_text, read_json_document

__all__ = ["ObservationModelError", "FORMAT", "write_observation_model", "read_observation_model",
           "confusion_for_model", "eps_confusion"]

FORMAT = "ubot-observation-model/1"


class ObservationModelError(ValueError):
    """A bad observation-model file; the message names the file and field."""


def eps_confusion(n: int, eps: float) -> np.ndarray:
    if n == 1:
        return np.ones((1, 1))
    return np.full((n, n), eps / (n - 1)) + np.eye(n) * (1.0 - eps - eps / (n - 1))


def write_observation_model(path: str | os.PathLike, keys: list[str], counts: np.ndarray, prior_eps: float = 0.01,
                            alpha: float = 2.0, provenance: dict | None = None) -> Path:
    counts = np.asarray(counts)
    if counts.shape != (len(keys), len(keys) + 1):
        raise ObservationModelError(f"counts of shape {counts.shape}: ({len(keys)}, {len(keys) + 1}) expected")
    doc = {"format": FORMAT, "aspects": list(keys), "counts": counts.astype(int).tolist(),
           "prior_eps": float(prior_eps), "pseudo_count": float(alpha), "provenance": provenance or {}}
    return atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def read_observation_model(path: str | os.PathLike) -> dict:
    """Read and validate; returns ``{"aspects", "counts", "prior_eps", "pseudo_count", "provenance"}``."""
    path = Path(path)
    doc = read_json_document(path, FORMAT, ObservationModelError)
    keys = doc.get("aspects")
    if not isinstance(keys, list) or not keys or not all(isinstance(k, str) for k in keys):
        raise ObservationModelError(f"{path}: field 'aspects' must be a non-empty list of aspect keys")
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ObservationModelError(f"{path}: field 'aspects' repeats {dup}")
    counts = doc.get("counts")
    if not isinstance(counts, list) or len(counts) != len(keys):
        raise ObservationModelError(f"{path}: field 'counts' must have one row per aspect ({len(keys)})")
    for i, row in enumerate(counts):
        if not isinstance(row, list) or len(row) != len(keys) + 1:
            raise ObservationModelError(f"{path}: counts[{i}] ({keys[i]}) must have {len(keys) + 1} entries "
                                        "(one per aspect, then 'no aspect')")
        for j, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ObservationModelError(f"{path}: counts[{i}][{j}] = {v!r} must be a non-negative integer")
    for field, lo, hi in (("prior_eps", 0.0, 1.0), ("pseudo_count", 0.0, math.inf)):
        v = doc.get(field)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v < hi:
            raise ObservationModelError(f"{path}: field {field!r} = {v!r} must be a number in [{lo}, {hi})")
    if doc["pseudo_count"] <= 0:
        raise ObservationModelError(f"{path}: field 'pseudo_count' must be > 0")
    return {"aspects": keys, "counts": np.array(counts, dtype=float), "prior_eps": float(doc["prior_eps"]),
            "pseudo_count": float(doc["pseudo_count"]), "provenance": doc.get("provenance", {})}


def confusion_for_model(doc: dict, model_keys: list[str]) -> np.ndarray:
    """The (|Z|, |Z|) row-stochastic P(z | a) over ``model_keys`` from a read file."""
    n = len(model_keys)
    prior = eps_confusion(n, doc["prior_eps"])
    conf = prior.copy()
    where = {k: i for i, k in enumerate(model_keys)}
    file_idx = [where.get(k, -1) for k in doc["aspects"]]
    counts = doc["counts"][:, :-1]
    alpha = doc["pseudo_count"]
    for fi, a in enumerate(file_idx):
        if a < 0:
            continue
        row = np.zeros(n)
        for fj, z in enumerate(file_idx):
            if z >= 0:
                row[z] += counts[fi, fj]
        conf[a] = (row + alpha * prior[a]) / (row.sum() + alpha)
    return conf

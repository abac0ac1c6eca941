"""A spherical Gaussian mixture fitted by EM, with the same bits on every processor.

The team's estimate of the resource clusters (`Knowledge`) feeds the defend tasks, so it is
a decision input: it must not depend on the processor's SIMD unit or BLAS kernel
(docs/determinism.md). This is scikit-learn's `GaussianMixture(covariance_type=
"spherical", init_params="k-means++")` algorithm, written with `swarm.numerics` (exp, log)
and numpy's fixed-order sums in place of BLAS products and SIMD transcendentals:

1. k-means++ seeding (Arthur and Vassilvitskii 2007, with 2 + floor(ln K) candidate
   centres per draw, as scikit-learn), then each point given to its nearest seed;
2. EM from those responsibilities until the mean log-likelihood per point rises by less
   than `tol`, or `max_iter` iterations.

Units: the points' (metres); variances in their square.
"""
from __future__ import annotations

import math

import numpy as np

from swarm import numerics as nm

_TINY = 10.0 * np.finfo(float).eps  # added to each component's weight, as scikit-learn
_LOG_2PI = 1.8378770664093453  # ln(2 pi)


def _sq_dist(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(n, k) squared distances, as dx*dx + dy*dy (no BLAS expansion)."""
    d = x[:, None, :] - c[None, :, :]
    d *= d
    return np.add.reduce(d, axis=2)


def kmeans_plusplus(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of k seed points, drawn by greedy k-means++ (each of 2 + ln k candidates
    drawn with probability proportional to its squared distance, the best one kept)."""
    n = len(x)
    trials = 2 + int(math.log(k))
    first = int(rng.integers(n))
    seeds = [first]
    closest = _sq_dist(x, x[[first]])[:, 0]
    for _ in range(1, k):
        total = float(np.add.reduce(closest))
        if total <= 0.0:  # every point sits on a seed: take the first unused one
            seeds.append(next(i for i in range(n) if i not in seeds))
            continue
        cum = np.cumsum(closest)
        cand = np.searchsorted(cum, rng.uniform(size=trials) * total, side="right")
        cand = np.minimum(cand, n - 1)
        pot = np.minimum(closest[:, None], _sq_dist(x, x[cand]))  # (n, trials)
        best = int(np.argmin(np.add.reduce(pot, axis=0)))
        seeds.append(int(cand[best]))
        closest = pot[:, best]
    return np.array(seeds, dtype=np.int64)


def _m_step(x: np.ndarray, resp: np.ndarray,
            reg_covar: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nk = np.add.reduce(resp, axis=0) + _TINY
    means = np.add.reduce(resp[:, :, None] * x[:, None, :], axis=0) / nk[:, None]
    sq = _sq_dist(x, means)
    var = np.add.reduce(resp * sq, axis=0) / (nk * x.shape[1]) + reg_covar
    return means, var, nk / len(x)


def _log_joint(x: np.ndarray, means: np.ndarray, var: np.ndarray,
               weights: np.ndarray) -> np.ndarray:
    """(n, k) log(weight_k N(x_n; mean_k, var_k I))."""
    d = x.shape[1]
    return (nm.log(weights) - 0.5 * (d * _LOG_2PI + d * nm.log(var))
            - 0.5 * _sq_dist(x, means) / var)


def _normalise(logp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(log-sum-exp per row (n,), responsibilities (n, k))."""
    top = logp.max(axis=1)
    lse = top + nm.log(np.add.reduce(nm.exp(logp - top[:, None]), axis=1))
    return lse, nm.exp(logp - lse[:, None])


def fit_spherical_gmm(x: np.ndarray, k: int, reg_covar: float, seed: int, tol: float = 1e-3,
                      max_iter: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(means (k, 2), variances (k,), weights (k,)) of a k-component spherical mixture of
    the points x (n, 2), n >= k >= 1; each variance is at least `reg_covar`."""
    x = np.asarray(x, dtype=np.float64)
    if not 1 <= k <= len(x):
        raise ValueError(f"fit_spherical_gmm: need 1 <= k <= {len(x)} points, got k={k}")
    seeds = kmeans_plusplus(x, k, np.random.default_rng(seed))
    resp = np.zeros((len(x), k))
    resp[np.arange(len(x)), np.argmin(_sq_dist(x, x[seeds]), axis=1)] = 1.0
    means, var, weights = _m_step(x, resp, reg_covar)
    bound = -np.inf
    for _ in range(max_iter):
        lse, resp = _normalise(_log_joint(x, means, var, weights))
        means, var, weights = _m_step(x, resp, reg_covar)
        prev, bound = bound, float(np.add.reduce(lse)) / len(x)
        if abs(bound - prev) < tol:
            break
    return means, var, weights

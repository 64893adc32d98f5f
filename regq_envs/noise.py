"""Exploration noise for reference actors: Ornstein-Uhlenbeck steering noise.

>>> import numpy as np
>>> ou_noise(np.random.default_rng(0), 4, 1, sigma=0.0, corr_s=0.5).tolist()
[[0.0], [0.0], [0.0], [0.0]]
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["ou_noise"]


def ou_noise(rng: np.random.Generator, n: int, d: int, sigma: float, corr_s: float,
             dt_s: float = 0.05) -> NDArray[np.float64]:
    """``(n, d)`` Ornstein-Uhlenbeck noise at ``dt_s`` steps: stationary std ``sigma``, lag-k
    autocorrelation ``exp(-k dt / corr_s)``; ``corr_s = 0`` gives white Gaussian noise."""
    decay = math.exp(-dt_s / corr_s) if corr_s > 0 else 0.0
    shocks = rng.normal(0.0, sigma, size=(n, d))
    out = np.empty((n, d))
    x = shocks[0]
    scale = math.sqrt(1.0 - decay * decay)
    for t in range(n):  # x <- decay x + sqrt(1 - decay^2) shock keeps the std at sigma
        out[t] = x = x if t == 0 else decay * x + scale * shocks[t]
    return out

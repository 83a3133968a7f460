"""The random draws every scene sampler shares (one Generator in, plain Python values out)."""

from __future__ import annotations

import numpy as np

from specdepth.colorspace import srgb_to_linear
from specdepth.scene.catalog import Float


def uniform(rng: np.random.Generator, lo_hi) -> float:
    """A float uniform in ``lo_hi``: a (low, high) pair or a catalogue :class:`Float`."""
    lo, hi = (lo_hi.lo, lo_hi.hi) if isinstance(lo_hi, Float) else lo_hi
    return float(rng.uniform(lo, hi))


def pick(rng: np.random.Generator, options, weights=None):
    """One of ``options``, uniformly or with relative ``weights``."""
    options = list(options)
    if weights is not None:
        p = np.asarray(weights, dtype=float)
        return options[int(rng.choice(len(options), p=p / p.sum()))]
    return options[int(rng.integers(len(options)))]


def srgb_color(rng: np.random.Generator, lo: float = 0.0, hi: float = 1.0) -> list[float]:
    """A colour uniform in sRGB (perceptually even), returned as linear RGB (Blender's space)."""
    return [float(x) for x in srgb_to_linear(rng.uniform(lo, hi, 3))]


def light_tint(rng: np.random.Generator) -> list[float]:
    """A light colour near white (warm to cool), linear RGB, max channel 1."""
    warm = float(rng.uniform(-1.0, 1.0))  # -1 cool, +1 warm
    c = np.array([1.0, 1.0 - 0.08 * abs(warm), 1.0]) - 0.25 * np.array([max(-warm, 0), 0, max(warm, 0)])
    return [float(x) for x in c / c.max()]

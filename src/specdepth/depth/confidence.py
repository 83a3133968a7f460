"""Learned removal: the networks' extra heads as soft per-pixel confidences of the energy.

Instead of the thesis's yes/no removal (:mod:`specdepth.depth.cleanup`), each pixel's rows of the
completion energy (:mod:`specdepth.depth.energy`) are weighted:

- data row, c_p = 1 / (1 + (odds(r_p) / odds(tau)) ** s), r_p the probability that the raw depth
  is missing or wrong (the reliability head, or the wrong-depth classifier refining it:
  :mod:`specdepth.nets.wrong_depth`), odds(r) = r / (1 - r): a logistic step in log-odds, 1/2 at
  r = tau (``reliability_midpoint``), as steep as s (``reliability_steepness``). The data weight
  lambda_D = 1000 outweighs the normal term by orders of magnitude, so a doubtful pixel must lose
  most of it to move at all, and a trusted one must keep all of it to stay where the camera put it;
- inside the predicted transparent mask (p_t > ``transparent_threshold``) the raw depth is
  dropped (c_p = 0, ClearGrasp's rule: what a D435 sees there is mostly the table behind the
  glass) unless the reliability head trusts it (r_p < ``transparent_trust``);
- normal rows, g_p = 1 / (1 + (theta_p / theta_0) ** 2), theta_p the normal's expected angular
  error from the confidence head's kappa (:func:`expected_angle`), theta_0 =
  ``confidence_angle_deg``: a normal expected to be theta_0 off counts half.

A data weight below :data:`MIN_DATA_WEIGHT` counts as 0: so slight a pull cannot hold a region
that only it ties to the observed depth (the energy would shrink such a region towards 0 m),
while the solver would count it as anchored; at 0 the region is an island and is filled
(:func:`specdepth.depth.complete.complete_depth`). The energy stays quadratic, so the solver and
its speed are unchanged.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: Data weights c_p below this are 0 (at the default settings: p(wrong) above about 0.73).
MIN_DATA_WEIGHT = 1e-3
#: The heads each part of the learned removal reads (``Guidance.extras``).
HEADS = {"use_reliability": "reliability", "use_transparent": "transparent", "use_confidence": "confidence"}


@dataclass(frozen=True)
class LearnedRemovalConfig:
    """Settings of :func:`learned_confidences` (chosen on validation scenes, docs/pipeline/notes.md).

    use_*: which heads take part (the ablations switch one off); reliability_midpoint,
    reliability_steepness: tau and s of the data weight (see the module docstring);
    transparent_threshold: probability above which a pixel is transparent; transparent_trust:
    reliability below which raw depth inside the transparent mask is kept; confidence_angle_deg:
    theta_0 of the normal weight, degrees.
    """

    use_reliability: bool = True
    reliability_midpoint: float = 0.6
    reliability_steepness: float = 12.0
    use_transparent: bool = True
    transparent_threshold: float = 0.5
    transparent_trust: float = 0.2
    use_confidence: bool = True
    confidence_angle_deg: float = 20.0

    def __post_init__(self) -> None:
        if not 0.0 < self.reliability_midpoint < 1.0:
            raise ValueError(f"reliability_midpoint must be in (0, 1), got {self.reliability_midpoint}")
        if not self.reliability_steepness > 0:
            raise ValueError(f"reliability_steepness must be positive, got {self.reliability_steepness}")
        for name in ("transparent_threshold", "transparent_trust"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 < self.confidence_angle_deg < 180.0:
            raise ValueError(f"confidence_angle_deg must be in (0, 180), got {self.confidence_angle_deg}")

    def heads(self) -> tuple[str, ...]:
        """The network heads this config needs."""
        return tuple(head for flag, head in HEADS.items() if getattr(self, flag))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class LearnedConfidences:
    """data: float32 (H, W) c_p in [0, 1]; normals: float32 (H, W) g_p in [0, 1], or None (all
    1: no confidence head used); dropped: bool (H, W), raw pixels whose data row is gone (c_p =
    0); transparent: bool (H, W), the predicted transparent mask (all False when unused)."""

    data: np.ndarray
    normals: np.ndarray | None
    dropped: np.ndarray
    transparent: np.ndarray


def expected_angle(kappa: np.ndarray) -> np.ndarray:
    """The angular error (radians) at which the aleatoric normal loss of Bae et al. (ICCV 2021,
    :func:`specdepth.nets.losses.angular_nll`) is minimal for concentration kappa >= 0:
    theta = 2 kappa / (kappa^2 + 1) + pi / (1 + exp(kappa pi)); pi / 2 at kappa = 0, about
    2 / kappa for large kappa. float32, the shape of ``kappa``."""
    k = np.maximum(np.asarray(kappa, dtype=np.float64), 0.0)
    with np.errstate(over="ignore"):
        theta = 2.0 * k / (k * k + 1.0) + math.pi / (1.0 + np.exp(np.minimum(k * math.pi, 700.0)))
    return theta.astype(np.float32)


def data_weight(p_wrong: np.ndarray, midpoint: float, steepness: float) -> np.ndarray:
    """c = 1 / (1 + (odds(p) / odds(midpoint)) ** steepness), float32 in [0, 1]; 0 at p = 1."""
    p = np.clip(np.asarray(p_wrong, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        ratio = (p / (1.0 - p)) / (midpoint / (1.0 - midpoint))
        return (1.0 / (1.0 + ratio**steepness)).astype(np.float32)


def missing_heads(config: LearnedRemovalConfig, available) -> list[str]:
    """The heads ``config`` needs that are not in ``available`` (names), sorted."""
    return sorted(set(config.heads()) - set(available))


def learned_confidences(raw: np.ndarray, extras: dict[str, np.ndarray],
                        config: LearnedRemovalConfig = LearnedRemovalConfig()) -> LearnedConfidences:
    """The per-pixel confidences of the energy from the networks' extra heads.

    raw: (H, W) metres, 0 = none; extras: head name -> float32 (H, W) at the depth's size
    (``Guidance.extras``: "reliability" probability, "transparent" probability, "confidence"
    kappa); config: which heads and how. Raises ValueError naming the heads that are missing.
    """
    missing = missing_heads(config, extras)
    if missing:
        raise ValueError(f"the learned removal needs the network heads {', '.join(missing)}, which these weights "
                         "lack; the thesis's removal (removal 'thesis') works without them")
    shape = raw.shape
    for name in config.heads():
        if extras[name].shape != shape:
            raise ValueError(f"head {name} is {extras[name].shape}, the depth {shape}: resize it to the depth's size")
    has_raw = np.isfinite(raw) & (raw > 0)
    data = np.ones(shape, dtype=np.float32)
    reliability = None
    if config.use_reliability:
        reliability = np.clip(np.nan_to_num(extras["reliability"], nan=1.0), 0.0, 1.0).astype(np.float32)
        data = data_weight(reliability, config.reliability_midpoint, config.reliability_steepness)
    transparent = np.zeros(shape, dtype=bool)
    if config.use_transparent:
        transparent = np.nan_to_num(extras["transparent"], nan=0.0) > config.transparent_threshold
        trusted = reliability < config.transparent_trust if reliability is not None else np.zeros(shape, bool)
        data[transparent & ~trusted] = 0.0
    data[~has_raw | (data < MIN_DATA_WEIGHT)] = 0.0
    normals = None
    if config.use_confidence:
        theta = expected_angle(np.nan_to_num(extras["confidence"], nan=0.0))
        theta_0 = math.radians(config.confidence_angle_deg)
        normals = (1.0 / (1.0 + (theta / np.float32(theta_0)) ** 2)).astype(np.float32)
    return LearnedConfidences(data=data.astype(np.float32), normals=normals, dropped=has_raw & (data == 0.0),
                              transparent=transparent)

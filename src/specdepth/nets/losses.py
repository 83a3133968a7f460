"""Training losses (thesis III.3).

- Normals: 1 - cos(angle) between predicted and true unit normals, averaged over valid pixels
  (the thesis' dot-product loss), or the angle itself in radians (``kind="angle"``; its gradient
  does not vanish near 0 the way 1 - cos does).
  ``kind="aleatoric"`` (with a confidence head κ): the angular NLL of Bae et al. (ICCV 2021),
  -log(κ² + 1) + κθ + log(1 + exp(-κπ)), θ the angle. Optional per-pixel ``weights`` (object-
  weighted training, :func:`specdepth.nets.weighting.object_weights`): sum(w l) / sum(w).
- Boundaries: binary cross-entropy on logits with weight ``boundary_weight`` (10, after Yang et
  al. as in the thesis) on boundary pixels and 1 elsewhere, averaged over the valid pixels
  (sum of weighted BCE / number of pixels, not / sum of weights).
- Reliability (masked by ``reliability_valid``) and transparent: plain BCE on logits, mean.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

NORMAL_LOSSES = ("cosine", "angle", "aleatoric")
BOUNDARY_WEIGHT = 10.0
_ANGLE_EPS = 1e-6


def _valid(valid: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor:
    """bool (B, H, W) from a (B, H, W) or (B, 1, H, W) mask, or all pixels."""
    if valid is None:
        return torch.ones(like.shape[0], *like.shape[2:], dtype=torch.bool, device=like.device)
    valid = valid.to(torch.bool)
    return valid[:, 0] if valid.ndim == 4 else valid


def normal_loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None = None,
                kind: str = "cosine", kappa: torch.Tensor | None = None,
                weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean normal loss over valid pixels; 0 when there are none.

    Args:
        pred: (B, 3, H, W) predicted normals (unit; they are normalised again here).
        target: (B, 3, H, W) true unit normals; zero vectors are invalid.
        valid: optional (B, H, W) or (B, 1, H, W) bool; ANDed with "target is not zero".
        kind: "cosine" (1 - cos, in [0, 2]), "angle" (radians, in [0, pi]) or "aleatoric"
            (:func:`angular_nll`, needs ``kappa``).
        kappa: (B, 1, H, W) confidence κ > 0 (the confidence head), for "aleatoric".
        weights: optional (B, H, W) or (B, 1, H, W) per-pixel weights >= 0: the mean becomes
            sum(w l) / sum(w) over the valid pixels (None: the plain mean).
    """
    if kind not in NORMAL_LOSSES:
        raise ValueError(f"normal loss kind must be one of {', '.join(NORMAL_LOSSES)}, got {kind!r}")
    if pred.shape != target.shape or pred.ndim != 4 or pred.shape[1] != 3:
        raise ValueError(f"pred and target must be (B, 3, H, W) of one shape, got {tuple(pred.shape)} and {tuple(target.shape)}")
    pred = pred.float()
    target = target.float()
    mask = _valid(valid, pred) & (target.norm(dim=1) > 0.5)
    cos = (F.normalize(pred, dim=1, eps=1e-6) * target).sum(dim=1)
    if kind == "cosine":
        per_pixel = 1.0 - cos
    else:
        per_pixel = torch.acos(cos.clamp(-1.0 + _ANGLE_EPS, 1.0 - _ANGLE_EPS))
        if kind == "aleatoric":
            if kappa is None:
                raise ValueError("the aleatoric normal loss needs the confidence head's kappa (heads: confidence)")
            per_pixel = angular_nll(per_pixel, kappa.float()[:, 0])
    if weights is None:
        count = mask.sum()
        return torch.where(mask, per_pixel, 0.0).sum() / count.clamp(min=1)
    w = weights.float()
    w = torch.where(mask, w[:, 0] if w.ndim == 4 else w, 0.0)
    return (w * torch.where(mask, per_pixel, 0.0)).sum() / w.sum().clamp(min=1e-12)


def angular_nll(angle: torch.Tensor, kappa: torch.Tensor) -> torch.Tensor:
    """Per-pixel angular NLL of Bae et al. (ICCV 2021, "Estimating and Exploiting the Aleatoric
    Uncertainty in Surface Normal Estimation"): -log(κ² + 1) + κθ + log(1 + exp(-κπ)), for
    angles θ (radians) and concentrations κ > 0 of one shape. Its minimum over κ is where
    θ = 2κ / (κ² + 1) + π / (1 + exp(κπ)): a small error asks for a large κ.

    >>> round(float(angular_nll(torch.tensor(0.5), torch.tensor(1.0))), 4)
    -0.1508
    """
    return -torch.log1p(kappa * kappa) + kappa * angle + F.softplus(-kappa * math.pi)


def boundary_loss(logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None = None,
                  boundary_weight: float = BOUNDARY_WEIGHT) -> torch.Tensor:
    """Weighted BCE of boundary logits; 0 when no pixel is valid.

    Args:
        logits: (B, 1, H, W) network output before the sigmoid.
        target: (B, 1, H, W) 1 = boundary, 0 = not (values in between are soft labels).
        valid: optional (B, H, W) or (B, 1, H, W) bool.
        boundary_weight: weight of boundary pixels (target 1); others weigh 1.
    """
    if logits.shape != target.shape or logits.ndim != 4 or logits.shape[1] != 1:
        raise ValueError(f"logits and target must be (B, 1, H, W) of one shape, got {tuple(logits.shape)} and {tuple(target.shape)}")
    logits = logits.float()
    target = target.float()
    mask = _valid(valid, logits)[:, None]
    weight = 1.0 + (boundary_weight - 1.0) * target
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    return torch.where(mask, weight * bce, 0.0).sum() / mask.sum().clamp(min=1)


def mask_bce(logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Mean BCE of (B, 1, H, W) logits against (B, 1, H, W) targets in [0, 1] over the ``valid``
    pixels ((B, H, W) or (B, 1, H, W) bool; None: all); 0 when none is valid."""
    if logits.shape != target.shape or logits.ndim != 4 or logits.shape[1] != 1:
        raise ValueError(f"logits and target must be (B, 1, H, W) of one shape, got {tuple(logits.shape)} and {tuple(target.shape)}")
    mask = _valid(valid, logits)[:, None]
    bce = F.binary_cross_entropy_with_logits(logits.float(), target.float(), reduction="none")
    return torch.where(mask, bce, 0.0).sum() / mask.sum().clamp(min=1)


def task_loss(outputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], normal_kind: str = "cosine",
              boundary_weight: float = BOUNDARY_WEIGHT, boundary_loss_weight: float = 1.0, object_share: float = 0.0,
              head_weights: dict[str, float] | None = None) -> tuple[torch.Tensor, dict[str, float]]:
    """Sum of the losses of the heads present in ``outputs``: normal (the confidence head's κ
    enters it when ``normal_kind`` is "aleatoric") + boundary_loss_weight x boundary (when both are
    present) + head_weights["reliability"] x BCE(reliability, masked by
    ``batch["reliability_valid"]``) + head_weights["transparent"] x BCE(transparent) (weights
    default 1). ``object_share`` > 0: the normal loss weighted by
    :func:`~specdepth.nets.weighting.object_weights` of ``batch["object"]`` (0: the plain mean).
    Returns (loss, {"normals", "boundary", "reliability", "transparent": floats, those present})."""
    head_weights = head_weights or {}
    parts: dict[str, torch.Tensor] = {}
    if "normals" in outputs:
        weights = None
        if object_share > 0:
            from specdepth.nets.weighting import object_weights

            valid = _valid(batch.get("valid"), outputs["normals"]) & (batch["normals"].float().norm(dim=1) > 0.5)
            weights = object_weights(batch["object"], object_share, valid)
        parts["normals"] = normal_loss(outputs["normals"], batch["normals"], batch.get("valid"), normal_kind,
                                       outputs.get("confidence"), weights)
    if "boundary" in outputs:
        parts["boundary"] = boundary_loss(outputs["boundary"], batch["boundary"], batch.get("valid"), boundary_weight)
    for name, valid_key in (("reliability", "reliability_valid"), ("transparent", None)):
        if name in outputs:
            parts[name] = mask_bce(outputs[name], batch[name], batch.get(valid_key) if valid_key else None)
    total = 0.0
    for k, v in parts.items():
        if k == "boundary":
            total = total + (boundary_loss_weight * v if "normals" in parts else v)
        elif k in ("reliability", "transparent"):
            total = total + float(head_weights.get(k, 1.0)) * v
        else:
            total = total + v
    return total, {k: float(v.detach()) for k, v in parts.items()}

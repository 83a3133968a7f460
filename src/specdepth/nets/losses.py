"""Training losses (thesis III.3).

- Normals: 1 - cos(angle) between predicted and true unit normals, averaged over valid pixels
  (the thesis' dot-product loss), or the angle itself in radians (``kind="angle"``; its gradient
  does not vanish near 0 the way 1 - cos does).
- Boundaries: binary cross-entropy on logits with weight ``boundary_weight`` (10, after Yang et
  al. as in the thesis) on boundary pixels and 1 elsewhere, averaged over the valid pixels
  (sum of weighted BCE / number of pixels, not / sum of weights).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

NORMAL_LOSSES = ("cosine", "angle")
BOUNDARY_WEIGHT = 10.0
_ANGLE_EPS = 1e-6


def _valid(valid: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor:
    """bool (B, H, W) from a (B, H, W) or (B, 1, H, W) mask, or all pixels."""
    if valid is None:
        return torch.ones(like.shape[0], *like.shape[2:], dtype=torch.bool, device=like.device)
    valid = valid.to(torch.bool)
    return valid[:, 0] if valid.ndim == 4 else valid


def normal_loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None = None,
                kind: str = "cosine") -> torch.Tensor:
    """Mean normal loss over valid pixels; 0 when there are none.

    Args:
        pred: (B, 3, H, W) predicted normals (unit; they are normalised again here).
        target: (B, 3, H, W) true unit normals; zero vectors are invalid.
        valid: optional (B, H, W) or (B, 1, H, W) bool; ANDed with "target is not zero".
        kind: "cosine" (1 - cos, in [0, 2]) or "angle" (radians, in [0, pi]).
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
    count = mask.sum()
    return torch.where(mask, per_pixel, 0.0).sum() / count.clamp(min=1)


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


def task_loss(outputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], normal_kind: str = "cosine",
              boundary_weight: float = BOUNDARY_WEIGHT, boundary_loss_weight: float = 1.0) -> tuple[torch.Tensor, dict[str, float]]:
    """Sum of the losses of the heads present in ``outputs`` (joint: normal + boundary_loss_weight
    x boundary). Returns (loss, {"normals": ..., "boundary": ...} as floats)."""
    parts: dict[str, torch.Tensor] = {}
    if "normals" in outputs:
        parts["normals"] = normal_loss(outputs["normals"], batch["normals"], batch.get("valid"), normal_kind)
    if "boundary" in outputs:
        parts["boundary"] = boundary_loss(outputs["boundary"], batch["boundary"], batch.get("valid"), boundary_weight)
    total = sum((boundary_loss_weight * v if k == "boundary" and len(parts) > 1 else v) for k, v in parts.items())
    return total, {k: float(v.detach()) for k, v in parts.items()}

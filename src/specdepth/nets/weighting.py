"""Per-pixel loss weights for object-weighted training: the objects of an image (its instance
mask > 0) weigh a fixed share of the image's loss however few pixels they cover."""

from __future__ import annotations

import numpy as np
import torch


def object_weights(object_mask, object_share: float = 0.5, valid=None):
    """float32 weights (..., H, W) with the shape of ``object_mask`` (bool, (H, W) or a batch
    (B, H, W); a torch tensor or a numpy array, returned as the same kind).

    Per image, over its counted pixels (``valid``, bool of the same shape; None: all): the object
    pixels together weigh ``object_share`` of the total and the others ``1 - object_share``,
    uniformly within each group; the weights sum to the number of counted pixels (mean 1), so
    ``(weights * loss).sum() / weights.sum()`` is a weighted mean on the scale of the plain
    one. Pixels outside ``valid`` weigh 0. An image with no object, or only object pixels, gets
    uniform weights 1 on its counted pixels.

    >>> object_weights(np.array([[True, False, False, False, False]]), object_share=0.6).tolist()
    [[3.0, 0.5, 0.5, 0.5, 0.5]]
    """
    if not 0.0 <= float(object_share) <= 1.0:
        raise ValueError(f"object_share must be in [0, 1], got {object_share}")
    as_numpy = isinstance(object_mask, np.ndarray)
    obj = torch.as_tensor(np.asarray(object_mask) if as_numpy else object_mask).bool()
    if obj.ndim < 2:
        raise ValueError(f"object_mask must be (H, W) or (B, H, W), got shape {tuple(obj.shape)}")
    counted = torch.ones_like(obj) if valid is None else torch.as_tensor(
        np.asarray(valid) if isinstance(valid, np.ndarray) else valid, device=obj.device).bool()
    if counted.shape != obj.shape:
        raise ValueError(f"valid has shape {tuple(counted.shape)}, object_mask {tuple(obj.shape)}")
    obj = obj & counted
    rest = counted & ~obj
    n = counted.sum(dim=(-2, -1), keepdim=True).to(torch.float64)
    n_obj = obj.sum(dim=(-2, -1), keepdim=True).to(torch.float64)
    n_rest = n - n_obj
    both = (n_obj > 0) & (n_rest > 0)
    w_obj = torch.where(both, object_share * n / n_obj.clamp(min=1), torch.ones_like(n))
    w_rest = torch.where(both, (1.0 - object_share) * n / n_rest.clamp(min=1), torch.ones_like(n))
    weights = (obj * w_obj + rest * w_rest).to(torch.float32)
    return weights.numpy() if as_numpy else weights

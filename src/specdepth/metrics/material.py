"""Material metrics (thesis IV.3): MSE over the output values and samples, MAE per parameter.

Values are the network's targets, in [0, 1]: metallic, roughness and the linear base colour
R, G, B. ``MSE = 1 / (O * N) * sum_i sum_j (y_ij - t_ij)^2`` over N samples and O outputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

PARAMETERS = ("metallic", "roughness", "r", "g", "b")


def material_metrics(pred: np.ndarray, truth: np.ndarray, names: Sequence[str]) -> dict:
    """{"samples", "mse", "rmse", "mae": {name: MAE}, "mse_per": {name: MSE}} of (N, O) arrays.

    >>> m = material_metrics(np.array([[0.5, 0.2]]), np.array([[0.3, 0.2]]), ("roughness", "r"))
    >>> round(m["mse"], 6), round(m["mae"]["roughness"], 6), m["mae"]["r"]
    (0.02, 0.2, 0.0)
    """
    pred = np.asarray(pred, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if pred.shape != truth.shape or pred.ndim != 2 or pred.shape[1] != len(names):
        raise ValueError(f"pred {pred.shape} and truth {truth.shape} must both be (N, {len(names)})")
    err = pred - truth
    out = {"samples": int(pred.shape[0]), "mse": float(np.mean(err**2)) if err.size else float("nan")}
    out["rmse"] = float(np.sqrt(out["mse"]))
    out["mae"] = {n: float(np.mean(np.abs(err[:, j]))) for j, n in enumerate(names)}
    out["mse_per"] = {n: float(np.mean(err[:, j] ** 2)) for j, n in enumerate(names)}
    return out


def truth_vector(material: dict, names: Sequence[str]) -> np.ndarray:
    """float32 (O,) target of a material.json dict ({"base_color": [r, g, b], "metallic", "roughness"})."""
    r, g, b = material["base_color"]
    values = {"metallic": material["metallic"], "roughness": material["roughness"], "r": r, "g": g, "b": b}
    return np.array([values[n] for n in names], dtype=np.float32)

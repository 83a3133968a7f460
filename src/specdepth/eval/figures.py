"""The evaluation's per-frame figures: a comparison (colour | raw | cleaned | Zhang & Funkhouser |
full pipeline | truth, thesis Fig. 39 plus cleaned and truth) and absolute-error maps. Kept small
(about 100-250 KB a PNG): low dpi, few panels."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from specdepth.eval.datasets import EvalFrame  # noqa: E402
from specdepth.viz.figures import comparison_figure, save_figure, side_colorbar  # noqa: E402

COMPARISON_PANELS = (("raw", "raw"), ("full_cleaned", "cleaned"), ("zhang_funkhouser", "Zhang & Funkhouser"),
                     ("full", "full pipeline"))
ERROR_PANELS = (("telea", "Telea"), ("zhang_funkhouser", "Zhang & Funkhouser"), ("full", "full pipeline"),
                ("oracle", "oracle (true guidance)"))
ERROR_MAX_MM = 30.0  # the error maps' colour scale: 0 .. this many millimetres
PANEL_WIDTH_IN = 2.3


def comparison_png(path: str | Path, frame: EvalFrame, maps: dict[str, np.ndarray]) -> None:
    """Write the comparison figure of one frame; ``maps``: method -> depth (H, W) metres."""
    depths = [(label, maps[key]) for key, label in COMPARISON_PANELS] + [("truth", frame.truth)]
    comparison_figure(path, frame.color, depths, title=f"{frame.dataset} {frame.name}", panel_width_in=PANEL_WIDTH_IN)


def error_png(path: str | Path, frame: EvalFrame, maps: dict[str, np.ndarray], object_rmse_m: dict[str, float]) -> None:
    """Write |depth - truth| in millimetres (0..ERROR_MAX_MM, grey where there is no truth) of the
    methods of ERROR_PANELS, the objects outlined; ``object_rmse_m``: method -> object-pixel RMSE
    (metres) for the panel titles."""
    truth = frame.truth
    h, w = truth.shape
    fig, axes = plt.subplots(1, len(ERROR_PANELS), figsize=(PANEL_WIDTH_IN * len(ERROR_PANELS) + 0.9,
                                                            PANEL_WIDTH_IN * h / w + 0.8), squeeze=False,
                             gridspec_kw={"left": 0.01, "right": 0.9, "bottom": 0.02, "top": 0.76, "wspace": 0.03})
    cmap = matplotlib.colormaps["magma"].with_extremes(bad=(0.5, 0.5, 0.5))
    image = None
    objects = frame.regions["objects"].astype(float)
    for ax, (key, label) in zip(axes[0], ERROR_PANELS):
        err = np.abs(maps[key].astype(np.float64) - truth) * 1000.0
        image = ax.imshow(np.ma.masked_where(~(truth > 0), err), cmap=cmap, vmin=0.0, vmax=ERROR_MAX_MM,
                          interpolation="nearest")
        if objects.any():
            ax.contour(objects, levels=[0.5], colors="cyan", linewidths=0.5)
        rmse = object_rmse_m.get(key)
        ax.set_title(label + (f"\nobject RMSE {1000 * rmse:.1f} mm" if rmse is not None and rmse == rmse else ""),
                     fontsize=8)
        ax.set_axis_off()
    side_colorbar(fig, image, "|error| [mm]", [0.915, 0.1, 0.012, 0.7])
    fig.suptitle(f"{frame.dataset} {frame.name}: absolute depth error (objects outlined)", fontsize=9, y=0.995)
    save_figure(fig, path, dpi=90)

"""Pictures: colourised depth with a stated scale, comparison figures."""

from specdepth.viz.colormap import colorize_depth, depth_range
from specdepth.viz.figures import comparison_figure

__all__ = ["colorize_depth", "depth_range", "comparison_figure"]

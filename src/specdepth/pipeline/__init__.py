"""The end-to-end depth correction: networks, wrong-depth removal, then global optimisation."""

from specdepth.pipeline.correct import CorrectionConfig, CorrectionResult, correct_depth, correct_frame
from specdepth.pipeline.guidance import DEFAULT_WEIGHTS, Guidance, GuidancePredictor

__all__ = ["CorrectionConfig", "CorrectionResult", "DEFAULT_WEIGHTS", "Guidance", "GuidancePredictor",
           "correct_depth", "correct_frame"]

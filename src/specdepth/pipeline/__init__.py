"""The end-to-end depth correction: wrong-depth removal, then global optimisation."""

from specdepth.pipeline.correct import CorrectionConfig, CorrectionResult, correct_depth

__all__ = ["CorrectionConfig", "CorrectionResult", "correct_depth"]

"""Never worse where the camera was right: a hand-computed 3x3 case, the mask, and pooling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from specdepth.metrics.preservation import RAW_KEPT_TOLERANCE_M, preservation_counts, preserved_fraction
from specdepth.truth import WRONG_DEPTH_M

TRUTH = np.array([[1.0, 1.0, 1.0],
                  [1.0, 1.0, 1.0],
                  [0.0, 1.0, 1.0]])
# right (0 mm off), right (8 mm), wrong (20 mm) / a hole, right, right / no truth, right (5 mm), right
RAW = np.array([[1.000, 1.008, 1.020],
                [0.0, 1.0, 1.0],
                [1.0, 0.995, 1.0]])
# kept (4 mm from raw), not kept (8 mm), - / -, no depth (0), no depth (NaN) / -, kept (4 mm), kept (0 mm)
PRED = np.array([[1.004, 1.0, 1.0],
                 [1.0, 0.0, np.nan],
                 [1.0, 0.999, 1.0]])


def test_constants():
    assert RAW_KEPT_TOLERANCE_M == 0.005 and WRONG_DEPTH_M == 0.010


def test_three_by_three_by_hand():
    counts = preservation_counts(PRED, RAW, TRUTH)
    assert counts == {"raw_right": 6, "raw_kept": 3}
    assert preserved_fraction(counts) == 0.5
    top = np.zeros((3, 3), bool)
    top[0] = True
    assert preservation_counts(PRED, RAW, TRUTH, top) == {"raw_right": 2, "raw_kept": 1}


def test_raw_itself_keeps_everything_and_an_offset_keeps_nothing():
    assert preservation_counts(RAW, RAW, TRUTH) == {"raw_right": 6, "raw_kept": 6}
    shifted = np.where(RAW > 0, RAW + 0.006, 0.0)
    assert preservation_counts(shifted, RAW, TRUTH)["raw_kept"] == 0
    assert preservation_counts(np.zeros((3, 3)), RAW, TRUTH)["raw_kept"] == 0


def test_no_right_pixel_is_nan():
    assert math.isnan(preserved_fraction({"raw_right": 0, "raw_kept": 0}))
    assert preservation_counts(PRED, np.zeros((3, 3)), TRUTH) == {"raw_right": 0, "raw_kept": 0}


def test_shapes_must_match():
    with pytest.raises(ValueError, match="pred and truth"):
        preservation_counts(np.zeros((2, 3)), RAW, TRUTH)
    with pytest.raises(ValueError, match="mask"):
        preservation_counts(PRED, RAW, TRUTH, np.ones((2, 2), bool))

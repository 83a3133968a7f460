import pytest

from specdepth.scene import SamplingSettings, sample_tabletop

N = 200


@pytest.fixture(scope="session")
def train_scenes():
    """200 default (train split) tabletop descriptions, sampled once for all tests."""
    return [sample_tabletop(7, i, SamplingSettings()) for i in range(N)]


@pytest.fixture(scope="session")
def heldout_scenes():
    return [sample_tabletop(7, i, SamplingSettings(split="heldout")) for i in range(N)]

"""The multigrid solver matches the exact minimiser, and completion recovers known depth."""

import numpy as np
import pytest

from specdepth.depth.complete import approximate_nearest_warm_start as nearest_fill
from specdepth.depth.complete import complete_depth, solve_direct
from specdepth.depth.energy import assemble_stencil
from specdepth.scene.analytic import make_solver_case


def _hole_rmse(a, b, holes):
    return float(np.sqrt(np.mean((a[holes].astype(np.float64) - b[holes]) ** 2)))


@pytest.mark.parametrize("kind, noisy", [("holes", False), ("holes", True), ("large_hole", False), ("sparse", False)])
@pytest.mark.parametrize("seed", [0, 1, 4])
def test_multigrid_matches_exact_minimiser(kind, noisy, seed):
    """Seed 4 has a 15-pixel cluster of boundary pixels held only by weak couplings: with a
    residual of 1e-11 it was still 8 mm off until every island got its exact sub-solve."""
    case = make_solver_case(kind, 212, 120, seed, noisy=noisy)
    fast = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics, fill_unanchored=False)
    exact = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics, method="direct")
    holes = ~case.observed
    assert fast.converged
    assert _hole_rmse(fast.depth, exact.depth, holes) <= 0.5e-3  # the bound: 0.5 mm
    assert np.abs(fast.depth - exact.depth).max() <= 2e-3


def test_isolated_object_in_a_large_hole_is_not_left_behind():
    """The trap of a loose tolerance: an object cut off by its boundary inside a large hole is
    tied to the rest only by the weak smoothness term; CG finds that mode late."""
    case = make_solver_case("large_hole", 424, 240, 0)
    exact = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics, method="direct")
    fast = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics, fill_unanchored=False)
    assert _hole_rmse(fast.depth, exact.depth, ~case.observed) <= 0.5e-3
    # the object is reported as unanchored: inside the hole and outlined by its boundary
    assert fast.unanchored.sum() > 500 and not fast.unanchored[case.observed].any()


def test_completion_recovers_analytic_depth_in_holes():
    case = make_solver_case("holes", 424, 240, 2)
    result = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics)
    holes = ~case.observed
    assert holes.mean() > 0.01
    # exact normals and boundaries: holes come back within a few millimetres of the truth
    assert _hole_rmse(result.depth, case.truth, holes) < 0.010
    assert np.all(np.isfinite(result.depth)) and result.depth.min() > 0


def test_observed_depth_is_kept():
    case = make_solver_case("holes", 212, 120, 0)
    result = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics)
    obs = case.observed
    assert np.abs(result.depth[obs] - case.depth_observed[obs]).max() < 2e-3


def test_direct_solve_is_the_minimiser():
    case = make_solver_case("sparse", 64, 48, 0)
    system = assemble_stencil(case.depth_observed, case.normals, case.boundary, case.intrinsics)
    x = solve_direct(system)
    residual = system.rhs - system.matvec(x)
    assert np.abs(residual).max() <= 1e-6 * np.abs(system.rhs).max()


def test_nearest_fill_takes_a_nearby_observed_value():
    depth = np.zeros((5, 7), dtype=np.float32)
    depth[0, 0], depth[4, 6] = 1.0, 2.0
    filled = nearest_fill(depth)
    assert filled[0, 1] == 1.0 and filled[4, 5] == 2.0 and filled[1, 1] == 1.0 and filled[3, 5] == 2.0
    assert set(np.unique(filled)) == {1.0, 2.0}


def test_refuses_an_empty_depth_map():
    case = make_solver_case("holes", 32, 24, 0)
    with pytest.raises(ValueError, match="no observed pixel"):
        complete_depth(np.zeros_like(case.depth_observed), case.normals, case.boundary, case.intrinsics)


def test_a_region_cut_off_by_boundaries_is_filled_from_its_surroundings():
    """An object outlined by its boundary inside a large hole: the energy alone shrinks it to ~0 m;
    the fill takes the boundary-free energy's depth given its surroundings (measured: 0.38 m
    truth, 0.43 m filled, mean error 51 mm against 380 mm)."""
    case = make_solver_case("large_hole", 424, 240, 0)
    left = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics, fill_unanchored=False)
    filled = complete_depth(case.depth_observed, case.normals, case.boundary, case.intrinsics)
    region = left.unanchored
    assert region.sum() > 500 and filled.unanchored_filled and not left.unanchored_filled
    assert np.abs(left.depth[region]).max() < 0.01  # pulled to 0 m
    error = np.abs(filled.depth[region] - case.truth[region])
    assert error.mean() < 0.08 and error.max() < 0.12
    # nothing outside the islands changes
    outside = ~filled.unanchored & case.observed
    assert np.abs(filled.depth[outside] - left.depth[outside]).max() < 1e-4
    assert filled.report()["unanchored_filled"] is True

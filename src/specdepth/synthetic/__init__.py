"""Synthetic scenes with exact ground truth, for the demo, tests and benchmarks (no Blender)."""

from specdepth.synthetic.analytic import (
    AnalyticScene,
    SolverCase,
    d435_intrinsics,
    depth_noise_sigma,
    make_solver_case,
    make_tabletop_scene,
)

__all__ = [
    "AnalyticScene",
    "SolverCase",
    "d435_intrinsics",
    "depth_noise_sigma",
    "make_solver_case",
    "make_tabletop_scene",
]

"""Analytic tabletop scenes with exact ground truth, ray-cast in numpy: no Blender, for the
tests and benchmarks (the data generator proper is the rest of :mod:`specdepth.scene`).

:func:`make_tabletop_scene` (:mod:`.tabletop`) samples a table, a wall and a few spheres,
boxes and cylinders from a seed, intersects every ray exactly (:mod:`.raycast`), shades the
colour image (:mod:`.shading`) and takes the raw depth from the rules-level D435 model
(:mod:`specdepth.sensor.rules`). :func:`make_solver_case` (:mod:`.cases`) turns a scene into a
depth-completion problem.
"""

from specdepth.scene.analytic.cases import SOLVER_KINDS, SolverCase, make_solver_case
from specdepth.scene.analytic.tabletop import (GLOSSY, MIRROR, ROUGH, AnalyticScene, d435_depth_intrinsics,
                                              make_tabletop_scene)

__all__ = ["GLOSSY", "MIRROR", "ROUGH", "SOLVER_KINDS", "AnalyticScene", "SolverCase", "d435_depth_intrinsics",
           "make_solver_case", "make_tabletop_scene"]

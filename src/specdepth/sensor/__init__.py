"""Depth-sensor simulation: what a RealSense D435 would have measured in a rendered scene.

Two levels (issue 4): ``rules`` works from the ground-truth passes only (fast); ``stereo``
renders the D435's two IR views under its dot projector and runs a stereo matcher.
"""

from specdepth.sensor.d435 import D435Rig, ir_intrinsics
from specdepth.sensor.rules import RulesParams, simulate_rules, simulate_rules_layers, write_raw_depth
from specdepth.sensor.warp import visible_from, warp_depth

__all__ = ["D435Rig", "RulesParams", "ir_intrinsics", "simulate_rules", "simulate_rules_layers", "visible_from",
           "warp_depth", "write_raw_depth"]

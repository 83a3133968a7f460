"""Depth-sensor simulation: what a RealSense D435 would have measured in a rendered scene.

Two levels: ``rules`` works from the ground-truth passes only (fast); ``stereo``
renders the D435's two IR views under its dot projector and runs a stereo matcher.
"""

from specdepth.sensor.d435 import D435Rig, ir_intrinsics
from specdepth.sensor.outputs import write_raw_depth, write_sensor_outputs
from specdepth.sensor.rules import RulesParams, simulate_rules, simulate_rules_layers
from specdepth.sensor.stereo import SGBMParams, match_disparity, stereo_raw_depth
from specdepth.sensor.warp import visible_from, warp_depth

__all__ = ["D435Rig", "RulesParams", "SGBMParams", "ir_intrinsics", "match_disparity", "simulate_rules",
           "simulate_rules_layers", "stereo_raw_depth", "visible_from", "warp_depth", "write_raw_depth",
           "write_sensor_outputs"]

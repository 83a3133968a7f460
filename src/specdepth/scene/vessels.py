"""Profiles of the vessel shapes: the hollow, thin-walled objects that real glass and clear
plastic come as (tumblers, cups, jars, vases, wine glasses, flasks).

A vessel is a surface of revolution about z, given as shells: lists of (r, z) points walked with
the solid on their left, so that revolving them gives outward normals. An open vessel is one
shell: from the bottom pole out and up the outer wall to the rim, across the rim, down the inner
wall and back to the axis above the base. A closed one is two: its outer surface pole to pole,
and its cavity, walked from the top pole out and down. Units: the shape's canonical frame
(:data:`specdepth.scene.catalog.SHAPES` ``base_dims``: radius = x / 2, height = z, foot at z = 0);
the Blender layer revolves and scales them. Blender-free, so the tests check them here.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import PchipInterpolator

#: Points along each curved wall (the revolved mesh has 48 segments around).
WALL_POINTS = 16


def _curve(knots_z, knots_r, z0: float, z1: float, n: int = WALL_POINTS) -> list[tuple[float, float]]:
    """(r, z) on a monotone cubic through the knots (no overshoot: the widest knot stays the
    widest point), n + 1 points from z0 to z1 (either direction) and the knots between."""
    f = PchipInterpolator(np.asarray(knots_z, float), np.asarray(knots_r, float))
    lo, hi = min(z0, z1), max(z0, z1)
    zs = np.union1d(np.linspace(lo, hi, n + 1), [z for z in knots_z if lo <= z <= hi])
    zs = zs if z1 >= z0 else zs[::-1]
    return [(float(f(z)), float(z)) for z in zs]


def _inner(outer: list[tuple[float, float]], wall: float, z_floor: float) -> list[tuple[float, float]]:
    """The inner wall of ``outer`` (walked upwards, z not decreasing), ``wall`` thick in r,
    walked downwards to ``z_floor``, ending on the axis; points where the wall would close
    are dropped."""
    pts = [(r - wall, z) for r, z in reversed(outer) if z > z_floor and r - wall > 0.2 * wall]
    r_floor = float(np.interp(z_floor, [z for _, z in outer], [r for r, _ in outer])) - wall
    return pts + [(max(r_floor, 0.2 * wall), z_floor), (0.0, z_floor)]


def vessel_shells(shape: str, dims, params: dict) -> list[list[tuple[float, float]]]:
    """Shells of vessel ``shape`` (catalogue name) with canonical ``dims`` (x, y, z) and its
    ``shape_params``; every wall is ``wall_ratio`` x the widest diameter thick."""
    radius, height = dims[0] / 2.0, dims[2]
    wall = params["wall_ratio"] * 2.0 * radius
    if shape in ("tumbler", "cup"):
        base = params.get("base_ratio", 0.06) * height
        if shape == "tumbler":  # straight wall, widening upwards
            bottom = radius / params["taper"]
            outer = _curve([0.0, height], [bottom, radius], 0.0, height, 2)
        else:  # rounded bowl of a cup: narrow foot, widest at the rim
            bottom = params["bottom_ratio"] * radius
            outer = _curve([0.0, 0.25 * height, height], [bottom, 0.5 * (bottom + radius) + 0.1 * radius, radius],
                           0.0, height)
        return [[(0.0, 0.0)] + outer + _inner(outer, wall, base)]
    if shape == "vase":  # foot, belly, neck, flared lip
        belly, neck_z = params["belly_height"] * height, 0.8 * height
        neck = params["neck_ratio"] * radius
        lip = min(neck * params["lip_flare"], radius)
        outer = _curve([0.0, belly, neck_z, height], [0.6 * radius, radius, neck, lip], 0.0, height)
        return [[(0.0, 0.0)] + outer + _inner(outer, wall, 1.5 * wall)]
    if shape == "flask":  # Erlenmeyer: a cone to a straight neck
        neck = params["neck_ratio"] * radius
        cone_top = params["cone_height"] * height
        fillet = 0.06 * height
        outer = [(radius - fillet * (1 - math.sin(a)), fillet * (1 - math.cos(a)))
                 for a in np.linspace(0.0, math.pi / 2, 5)]
        outer += [(radius + (neck - radius) * t, fillet + (cone_top - fillet) * t) for t in np.linspace(0.1, 1.0, 10)]
        outer += [(neck, cone_top + (height - cone_top) * t) for t in (0.5, 1.0)]
        return [[(0.0, 0.0)] + outer + _inner(outer, wall, 1.5 * wall)]
    if shape == "jar":  # straight body, rounded shoulder, wide neck; open or with a lid
        shoulder = params["shoulder_height"] * height
        neck = params["neck_ratio"] * radius
        neck_z = shoulder + 0.6 * (height - shoulder)
        outer = [(radius, 0.0), (radius, shoulder)]
        outer += [(neck + (radius - neck) * math.cos(a), shoulder + (neck_z - shoulder) * math.sin(a))
                  for a in np.linspace(0.1, math.pi / 2, 8)]
        outer += [(neck, height)]
        if params["lid"] == "open":
            return [[(0.0, 0.0)] + outer + _inner(outer, wall, 1.5 * wall)]
        cavity = [(0.0, height - wall)] + _inner(outer, wall, 1.5 * wall)
        cavity = [cavity[0]] + [(r, min(z, height - wall)) for r, z in cavity[1:]]
        return [[(0.0, 0.0)] + outer + [(0.0, height)], cavity]
    if shape == "wine_glass":  # foot, stem, bowl
        foot_r = params["foot_ratio"] * radius
        stem_r = params["stem_ratio"] * radius
        bowl_z = params["stem_height"] * height
        foot_t = max(0.02 * height, wall)
        depth = height - bowl_z
        rim = params["rim_ratio"] * radius
        bowl = _curve([bowl_z, bowl_z + 0.15 * depth, bowl_z + 0.55 * depth, height],
                      [stem_r, 0.6 * radius, radius, rim], bowl_z, height)
        outer = [(foot_r, 0.0), (foot_r, foot_t), (stem_r, foot_t + 0.04 * height)] + bowl
        floor = bowl_z + 0.2 * depth
        inner = _inner(bowl, wall, floor)
        return [[(0.0, 0.0)] + outer + inner]
    raise NotImplementedError(f"{shape!r} is not a vessel")

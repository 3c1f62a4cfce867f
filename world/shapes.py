"""Triangle meshes and 2D outlines of the world's primitive solids, built with elementwise float64 only.

No matrix products (they may dispatch per CPU) and no libm trigonometry: vertices are placed with
explicit bus.detmath sin/cos terms.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from bus import detmath


@dataclass(frozen=True)
class Solid:
    """A mesh in its own frame: vertices (n, 3) float64 m, faces (k, 3) int64, and the 2D outline
    (shapely geometry, same frame) that the robot's footprint collides with."""

    vertices: np.ndarray
    faces: np.ndarray
    outline: BaseGeometry


def prism(polygon_xy: np.ndarray, z0_m: float, z1_m: float) -> Solid:
    """A vertical prism over a simple polygon (n, 2), counter-clockwise or not, from z0_m to z1_m."""
    pts = np.asarray(polygon_xy, dtype=np.float64)
    poly = Polygon(pts)
    if not poly.is_valid or poly.area <= 0:
        raise ValueError("prism footprint must be a simple polygon with positive area")
    if not poly.exterior.is_ccw:
        pts = pts[::-1]
        poly = Polygon(pts)
    n = pts.shape[0]
    bottom = np.column_stack([pts, np.full(n, z0_m)])
    top = np.column_stack([pts, np.full(n, z1_m)])
    vertices = np.vstack([bottom, top])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    for a, b, c in _cap_triangles(pts, poly):
        faces += [(a, c, b), (n + a, n + b, n + c)]
    return Solid(vertices, np.asarray(faces, dtype=np.int64), poly)


def _cap_triangles(pts: np.ndarray, poly: Polygon) -> list[tuple[int, int, int]]:
    """Counter-clockwise triangles (vertex index triples) covering the polygon."""
    n = pts.shape[0]
    if n <= 4 or poly.convex_hull.area - poly.area < 1e-12:
        return [(0, i, i + 1) for i in range(1, n - 1)]
    index = {(float(x), float(y)): i for i, (x, y) in enumerate(pts)}
    out = []
    for t in shapely.constrained_delaunay_triangles(poly).geoms:
        ids = [index[(x, y)] for x, y in list(t.exterior.coords)[:3]]
        if not Polygon(pts[ids]).exterior.is_ccw:
            ids.reverse()
        out.append(tuple(ids))
    return out


def box(length_m: float, width_m: float, height_m: float) -> Solid:
    """An axis-aligned box centred on the origin in x, y, standing on z = 0."""
    hl, hw = length_m / 2, width_m / 2
    return prism(np.array([(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]), 0.0, height_m)


def cylinder(radius_m: float, height_m: float, sections: int = 16) -> Solid:
    """A vertical cylinder (a regular `sections`-gon prism circumscribing the circle) on z = 0."""
    r = radius_m / detmath.cos(math.pi / sections)
    angles = 2 * math.pi * (np.arange(sections) + 0.5) / sections
    pts = np.column_stack([r * detmath.cos(angles), r * detmath.sin(angles)])
    return prism(pts, 0.0, height_m)


def wall(a: tuple[float, float], b: tuple[float, float], thickness_m: float, height_m: float) -> Solid:
    """A wall box along segment a-b (world frame), lengthened by thickness/2 at both ends."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.sqrt(dx * dx + dy * dy)
    if length <= 0:
        raise ValueError("wall segment has zero length")
    ux, uy = dx / length, dy / length
    nx, ny = -uy, ux
    h = thickness_m / 2
    ax, ay = a[0] - ux * h, a[1] - uy * h
    bx, by = b[0] + ux * h, b[1] + uy * h
    pts = np.array([(ax - nx * h, ay - ny * h), (bx - nx * h, by - ny * h), (bx + nx * h, by + ny * h),
                    (ax + nx * h, ay + ny * h)])
    return prism(pts, 0.0, height_m)


def place(solid: Solid, pose: tuple[float, float, float]) -> tuple[np.ndarray, BaseGeometry]:
    """The solid's vertices (n, 3) and outline moved to pose (x_m, y_m, theta_rad)."""
    x, y, theta = pose
    c, s = detmath.cos(theta), detmath.sin(theta)
    v = solid.vertices
    out = np.empty_like(v)
    out[:, 0] = v[:, 0] * c - v[:, 1] * s + x
    out[:, 1] = v[:, 0] * s + v[:, 1] * c + y
    out[:, 2] = v[:, 2]
    outline = shapely.transform(solid.outline, lambda p: np.column_stack(
        [p[:, 0] * c - p[:, 1] * s + x, p[:, 0] * s + p[:, 1] * c + y]))
    return out, outline

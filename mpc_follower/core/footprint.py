# Copyright 2026 mpc_follower developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The robot's footprint: a disc or a polygon given in Nav2's string form, and its geometry.

A polygon is parsed from Nav2's ``footprint`` parameter (``'[[x, y], [x, y], ...]'`` in the
base frame, metres), validated, and replaced by its convex hull (counter-clockwise): every
check in the core works on convex polygons, and the hull contains the polygon, so this is
conservative for the rare concave footprint.
"""

from __future__ import annotations

import ast

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# A footprint whose convex hull has less area than this (m^2) is degenerate.
MIN_AREA = 1e-6


def parse_footprint(text: str | ArrayLike) -> FloatArray | None:
    """
    Parse and validate a footprint polygon; return its vertices (P, 2), or None if unset.

    ``text`` is Nav2's form ``'[[0.3, 0.2], [0.3, -0.2], [-0.3, -0.2], [-0.3, 0.2]]'`` or
    a sequence of [x, y] pairs. ``''`` and ``'[]'`` mean no polygon (the disc is used).
    Raises ``ValueError`` naming the problem: not a list of [x, y] pairs, fewer than 3
    points, non-finite coordinates, or a degenerate (zero-area) polygon.
    """
    if isinstance(text, str):
        stripped = text.strip()
        if stripped in ('', '[]'):
            return None
        try:
            value = ast.literal_eval(stripped)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            raise ValueError(f'footprint: not of the form "[[x, y], [x, y], ...]": '
                             f'{text!r}') from None
    else:
        value = text
    try:
        points = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'footprint: must be a list of [x, y] pairs, got {text!r}') from None
    if points.size == 0:
        return None
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f'footprint: must be a list of [x, y] pairs, got {text!r}')
    if len(points) < 3:
        raise ValueError(f'footprint: needs at least 3 points, got {len(points)}')
    if not np.all(np.isfinite(points)):
        raise ValueError(f'footprint: coordinates must be finite, got {text!r}')
    hull = convex_hull(points)
    if len(hull) < 3 or polygon_area(hull) < MIN_AREA:
        raise ValueError(f'footprint: degenerate polygon (area < {MIN_AREA:g} m^2): {text!r}')
    return hull


def convex_hull(points: ArrayLike) -> FloatArray:
    """Return the convex hull of 2-D points, counter-clockwise, no repeated or collinear ones."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=float)})
    if len(pts) < 3:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 0.0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def polygon_area(polygon: ArrayLike) -> float:
    """Return the absolute area of a simple polygon (shoelace formula, m^2)."""
    p = np.asarray(polygon, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def circumradius(polygon: FloatArray | None, radius: float) -> float:
    """Return the radius about the base origin of the circle containing the footprint (m)."""
    if polygon is None:
        return float(radius)
    return float(np.max(np.hypot(polygon[:, 0], polygon[:, 1])))


def edge_planes(polygon: FloatArray) -> tuple[FloatArray, FloatArray]:
    """
    Return the outward unit normals (E, 2) and offsets (E,) of a convex CCW polygon's edges.

    A point q is inside iff ``normals @ q <= offsets`` for every edge; inside the polygon
    offset outwards by d (edges pushed out, corners mitred: a superset of the polygon
    inflated by d with round corners) iff ``normals @ q <= offsets + d``.
    """
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.hypot(normals[:, 0], normals[:, 1])[:, None]
    return normals, np.einsum('ij,ij->i', normals, polygon)


class ConvexPolygon:
    """A convex CCW polygon with its edges precomputed (for repeated distance queries)."""

    def __init__(self, vertices: ArrayLike) -> None:
        """Hold ``vertices`` (P, 2), convex and counter-clockwise."""
        self.vertices = np.asarray(vertices, dtype=float)
        self.edges = np.roll(self.vertices, -1, axis=0) - self.vertices
        self.len2 = np.einsum('ij,ij->i', self.edges, self.edges)
        self.normals, self.offsets = edge_planes(self.vertices)

    def distance(self, points: ArrayLike) -> FloatArray:
        """Return the distances (K,) from the points to the polygon (0 inside), in m."""
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        a, d = self.vertices, self.edges
        wx = q[:, :1] - a[:, 0]
        wy = q[:, 1:] - a[:, 1]
        t = np.clip((wx * d[:, 0] + wy * d[:, 1]) / self.len2, 0.0, 1.0)
        edge = np.hypot(wx - t * d[:, 0], wy - t * d[:, 1]).min(axis=1)
        inside = np.all(q @ self.normals.T <= self.offsets, axis=1)
        return np.where(inside, 0.0, edge)


def polygon_distance(points: ArrayLike, polygon: FloatArray) -> FloatArray:
    """Return the distance (K,) from each point to a convex CCW polygon (0 inside), in m."""
    return ConvexPolygon(polygon).distance(points)


def describe_footprint(polygon: FloatArray | None, radius: float) -> str:
    """Return a one-line description of the footprint (for logs)."""
    if polygon is None:
        return f'disc of radius {radius:g} m'
    return (f'polygon of {len(polygon)} vertices, circumradius '
            f'{circumradius(polygon, radius):.3f} m, area {polygon_area(polygon):.3f} m^2')

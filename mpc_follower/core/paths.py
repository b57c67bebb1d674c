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
Built-in paths: docs/method.md's sine, a figure-eight, a square, a line, a circle, a cusp.

Each returns a float ndarray (M, 2) of [x, y] points, or (M, 3) [x, y, yaw] for the cusp path,
whose yaw says which way the robot faces (and so where it drives backwards).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def sine_path(length: float = 14.4, amplitude: float = 1.0, wavenumber: float = 1.0,
              spacing: float = 0.0045) -> FloatArray:
    """Return y = amplitude * sin(wavenumber * x) for x in [0, length] (docs/method.md's path)."""
    n = max(2, int(round(length / spacing)) + 1)
    x = np.linspace(0.0, length, n)
    return np.column_stack([x, amplitude * np.sin(wavenumber * x)])


def figure_eight(radius: float = 2.0, points: int = 800, laps: float = 1.0) -> FloatArray:
    """Return a lemniscate of Gerono through the origin (it crosses itself there)."""
    t = np.linspace(0.0, 2.0 * np.pi * laps, max(8, int(points * laps)) + 1)
    return np.column_stack([radius * np.sin(t), radius * np.sin(t) * np.cos(t)])


def square(side: float = 3.0, points_per_side: int = 60, laps: int = 1) -> FloatArray:
    """Return a counter-clockwise square from the origin with sharp 90 degree corners."""
    corners = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    pts = []
    for lap in range(laps):
        for i in range(4):
            a, b = corners[i], corners[(i + 1) % 4]
            s = np.linspace(0.0, 1.0, points_per_side, endpoint=False)[:, None]
            pts.append(a + s * (b - a))
    pts.append(corners[:1])
    return np.vstack(pts)


def straight_line(length: float = 5.0, heading: float = 0.0, points: int = 100,
                  start: tuple[float, float] = (0.0, 0.0)) -> FloatArray:
    """Return a straight segment from ``start`` along ``heading``."""
    s = np.linspace(0.0, length, max(2, points))
    return np.column_stack([start[0] + s * np.cos(heading), start[1] + s * np.sin(heading)])


def circle(radius: float = 2.0, points: int = 400, laps: float = 1.0) -> FloatArray:
    """Return a counter-clockwise circle starting at the origin, heading +x."""
    t = np.linspace(0.0, 2.0 * np.pi * laps, max(8, int(points * laps)) + 1)
    return np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))])


def cusp_path(length: float = 3.0, radius: float = 1.5, points: int = 200) -> FloatArray:
    """
    Return a path with one cusp: forward along +x, then backwards along an arc.

    Like a parking manoeuvre: the robot drives forward ``length`` metres, stops, and
    reverses along a quarter circle (facing the same way it drove in). Yaw is given.
    """
    n1 = max(2, points // 2)
    x1 = np.linspace(0.0, length, n1)
    seg1 = np.column_stack([x1, np.zeros(n1), np.zeros(n1)])
    # Reverse: the rear of the robot leads; heading stays the forward tangent's opposite.
    t = np.linspace(0.0, np.pi / 2.0, max(2, points - n1 + 1))[1:]
    cx, cy = length, radius
    xs = cx - radius * np.sin(t)
    ys = cy - radius * np.cos(t)
    # Travel direction is d/dt(x, y) = (-cos t, sin t); the robot faces the opposite way.
    yaw = np.arctan2(-np.sin(t), np.cos(t))
    seg2 = np.column_stack([xs, ys, yaw])
    return np.vstack([seg1, seg2])


PATHS: dict[str, Callable[..., FloatArray]] = {
    'sine': sine_path,
    'figure_eight': figure_eight,
    'square': square,
    'straight_line': straight_line,
    'circle': circle,
    'cusp': cusp_path,
}


def make_path(name: str, **kwargs: Any) -> FloatArray:
    """Build a built-in path by name (see ``PATHS``); keyword arguments go to its function."""
    try:
        fn = PATHS[name]
    except KeyError:
        raise ValueError(f'unknown path {name!r}; choose one of {sorted(PATHS)}') from None
    return fn(**kwargs)

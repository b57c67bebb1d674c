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
Path files: the points of a CSV or YAML file (ROS-free: the path publisher, ``tune``).

* ``.csv``: columns ``x, y`` or ``x, y, yaw`` (comma separated; ``#`` comments and blank
  lines skipped). A first row that is not numeric is a header; a header naming ``x``,
  ``y`` (and ``yaw``) columns selects them by name, in any order, among other columns.
* ``.yaml`` / ``.yml``: a list of ``[x, y]``, ``[x, y, yaw]`` or ``{x: .., y: .., yaw: ..}``
  entries, or a mapping whose ``points`` (or ``poses``) key holds such a list.

Either every point has a yaw or none has. Values must be finite; at least 2 points.
"""

from __future__ import annotations

import csv
import os
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray
import yaml

FloatArray = NDArray[np.float64]


class PathFileError(ValueError):
    """A path file that cannot be read or does not hold a valid path."""


def _finite_points(rows: list[list[float]], source: str) -> FloatArray:
    widths = {len(r) for r in rows}
    if len(widths) > 1:
        raise PathFileError(f'{source}: either every point has a yaw or none has')
    a = np.array(rows, dtype=float)
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] not in (2, 3):
        raise PathFileError(f'{source}: need at least 2 points of [x, y] or [x, y, yaw], '
                            f'got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        bad = int(np.argmax(~np.all(np.isfinite(a), axis=1)))
        raise PathFileError(f'{source}: point {bad} is not finite: {a[bad].tolist()}')
    return a


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def load_csv(path: str) -> FloatArray:
    """Read x, y[, yaw] points from a CSV file (header optional, see the module doc)."""
    with open(path, newline='', encoding='utf-8') as f:
        reader = csv.reader(f)
        # (file line number, cells): numbered before comments and blank lines are dropped.
        numbered = [(reader.line_num, [c.strip() for c in row]) for row in reader]
    numbered = [(n, r) for n, r in numbered if r and any(r) and not r[0].startswith('#')]
    if not numbered:
        raise PathFileError(f'{path}: no points')
    columns = None
    first = numbered[0][1]
    if any(_number(c) is None for c in first):
        names = [c.lower() for c in first]
        if 'x' in names and 'y' in names:
            columns = [names.index('x'), names.index('y')]
            if 'yaw' in names:
                columns.append(names.index('yaw'))
        elif len(first) not in (2, 3):
            raise PathFileError(f'{path}: header {first} names no x and y columns')
        numbered = numbered[1:]
    points = []
    for line, row in numbered:
        cells = [row[i] if i < len(row) else '' for i in columns] if columns else row
        if columns is None and len(cells) not in (2, 3):
            raise PathFileError(f'{path}: line {line}: expected x,y or x,y,yaw, got {row}')
        values = [_number(c) for c in cells]
        if any(v is None for v in values):
            raise PathFileError(f'{path}: line {line}: not a number in {row}')
        points.append(values)
    return _finite_points(points, path)


def load_yaml(path: str) -> FloatArray:
    """Read points from a YAML file (list of [x, y(, yaw)] or {x, y(, yaw)}, see module doc)."""
    with open(path, encoding='utf-8') as f:
        try:
            data = yaml.safe_load(f)
        except yaml.YAMLError as exc:
            raise PathFileError(f'{path}: not valid YAML: {exc}') from None
    if isinstance(data, Mapping):
        key = next((k for k in ('points', 'poses') if k in data), None)
        if key is None:
            raise PathFileError(f'{path}: a mapping needs a "points" list')
        data = data[key]
    if not isinstance(data, list):
        raise PathFileError(f'{path}: expected a list of points, got {type(data).__name__}')
    points = []
    for i, item in enumerate(data):
        if isinstance(item, Mapping):
            if 'x' not in item or 'y' not in item:
                raise PathFileError(f'{path}: point {i} needs x and y: {item}')
            values = [item['x'], item['y']] + ([item['yaw']] if 'yaw' in item else [])
        elif isinstance(item, (list, tuple)) and len(item) in (2, 3):
            values = list(item)
        else:
            raise PathFileError(f'{path}: point {i}: expected [x, y(, yaw)] or '
                                f'{{x, y(, yaw)}}, got {item!r}')
        try:
            points.append([float(v) for v in values])
        except (TypeError, ValueError):
            raise PathFileError(f'{path}: point {i}: not a number in {item!r}') from None
    return _finite_points(points, path)


def load_path_file(path: str) -> FloatArray:
    """Read a CSV or YAML path file by its extension; raise ``PathFileError`` if bad."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in ('.csv', '.yaml', '.yml'):
        raise PathFileError(f'{path}: unknown path file type {ext!r} (use .csv, .yaml, .yml)')
    try:
        return load_csv(path) if ext == '.csv' else load_yaml(path)
    except OSError as exc:
        raise PathFileError(f'{path}: cannot read: {exc.strerror or exc}') from None
    except UnicodeDecodeError:
        raise PathFileError(f'{path}: not a text file') from None


def build_shape(shape: str, shape_params: str = '', what: str = 'shape_params') -> FloatArray:
    """
    Build a built-in path from its name and a YAML/JSON mapping of its keyword arguments.

    A ValueError names ``what`` (the parameter or option the arguments came from).
    """
    kwargs: Any = {}
    if shape_params.strip():
        try:
            kwargs = yaml.safe_load(shape_params)
        except yaml.YAMLError as exc:
            raise ValueError(f'{what}: not valid YAML/JSON: {exc}') from None
        if not isinstance(kwargs, Mapping):
            raise ValueError(f'{what}: must be a mapping, got {shape_params!r}')
    from mpc_follower.core.paths import make_path
    try:
        points = make_path(shape, **dict(kwargs))
    except TypeError as exc:
        raise ValueError(f'{what}: {exc}') from None
    return np.asarray(points, dtype=float)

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
Rigid transforms in 3-D and the small TF buffer the controller needs (numpy only).

A ``Transform`` ``T_a_b`` is the pose of frame ``b`` in frame ``a`` (what a
``geometry_msgs/TransformStamped`` with ``header.frame_id = a``, ``child_frame_id = b``
carries): it maps a point given in ``b`` to ``a``. ``T_a_b * T_b_c = T_a_c``.
Rotations are unit quaternions ``[x, y, z, w]`` (the ROS order).

``TransformBuffer`` holds the TF tree (every child has one parent; a child that gets a new
parent is re-parented, its old edge dropped), a short history per dynamic edge, and answers
``lookup(target, source)`` with ``T_target_source`` chained through the common ancestor in
3-D, interpolating each dynamic edge at the asked time (translation linear, rotation slerp)
or using each edge's latest transform. Errors are values (``LookupResult.error``), never
exceptions: unknown frame, frames in different trees, a dynamic edge on the chain not updated
for ``transform_timeout`` seconds (stamps in the future, as AMCL sends, are fresh), a time
outside an edge's history. Static edges (``/tf_static``) never go stale and have no history.
"""

from __future__ import annotations

from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, field
import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# Below this norm a quaternion carries no rotation and is refused.
_MIN_QUATERNION_NORM = 1e-9
# Below this length the projection of a frame's x-axis on the plane gives no heading.
_MIN_PLANAR_AXIS = 1e-9


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """Return vector ``v`` rotated by the unit quaternion ``q`` ``[x, y, z, w]``."""
    qx, qy, qz, qw = q
    vx, vy, vz = v
    # v' = v + 2 w (u x v) + 2 u x (u x v), with u = (qx, qy, qz).
    cx = qy * vz - qz * vy
    cy = qz * vx - qx * vz
    cz = qx * vy - qy * vx
    ccx = qy * cz - qz * cy
    ccy = qz * cx - qx * cz
    ccz = qx * cy - qy * cx
    return (vx + 2.0 * (qw * cx + ccx), vy + 2.0 * (qw * cy + ccy),
            vz + 2.0 * (qw * cz + ccz))


def _quaternion_product(a: Sequence[float],
                        b: Sequence[float]) -> tuple[float, float, float, float]:
    """Return the Hamilton product ``a b`` of quaternions ``[x, y, z, w]``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@dataclass(frozen=True)
class Transform:
    """
    A rigid transform: ``translation`` ``(3,)`` and unit quaternion ``rotation`` ``(4,)``.

    The constructor normalizes the quaternion; a quaternion of zero or non-finite norm, or a
    non-finite translation, is a ValueError. Both arrays are read-only.
    """

    translation: FloatArray = field(default_factory=lambda: np.zeros(3))
    rotation: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        t = np.array(self.translation, dtype=float).reshape(3)
        q = np.array(self.rotation, dtype=float).reshape(4)
        tx, ty, tz = t.tolist()
        if not (math.isfinite(tx) and math.isfinite(ty) and math.isfinite(tz)):
            raise ValueError(f'translation: must be finite, got {t.tolist()}')
        x, y, z, w = q.tolist()
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if not math.isfinite(norm) or norm < _MIN_QUATERNION_NORM:
            raise ValueError(f'rotation: quaternion of zero or non-finite norm {q.tolist()}')
        if norm != 1.0:
            q /= norm
        t.flags.writeable = False
        q.flags.writeable = False
        object.__setattr__(self, 'translation', t)
        object.__setattr__(self, 'rotation', q)

    @classmethod
    def _of(cls, translation: Sequence[float], rotation: Sequence[float]) -> Transform:
        """Return a transform of finite values and a quaternion of norm ~1, unchecked."""
        x, y, z, w = rotation
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        t = np.array(translation, dtype=float)
        q = np.array((x / norm, y / norm, z / norm, w / norm))
        t.flags.writeable = False
        q.flags.writeable = False
        transform = object.__new__(cls)
        object.__setattr__(transform, 'translation', t)
        object.__setattr__(transform, 'rotation', q)
        return transform

    @classmethod
    def identity(cls) -> Transform:
        """Return the identity transform."""
        return cls()

    @classmethod
    def from_2d(cls, x: float, y: float, yaw: float) -> Transform:
        """Return the planar pose ``(x, y, yaw)`` (z = 0, rotation about +z)."""
        half = 0.5 * float(yaw)
        return cls(np.array([x, y, 0.0], dtype=float),
                   np.array([0.0, 0.0, math.sin(half), math.cos(half)]))

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Transform:
        """Return the transform of a 4x4 homogeneous matrix (its rotation part orthonormal)."""
        m = np.asarray(matrix, dtype=float).reshape(4, 4)
        r = m[:3, :3]
        # Shepperd's method: pick the largest of the four squared components.
        trace = float(np.trace(r))
        diag = (trace, r[0, 0], r[1, 1], r[2, 2])
        k = int(np.argmax(diag))
        if k == 0:
            s = 2.0 * math.sqrt(1.0 + trace)
            q = ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
                 (r[1, 0] - r[0, 1]) / s, 0.25 * s)
        elif k == 1:
            s = 2.0 * math.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 0.0))
            q = (0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s,
                 (r[2, 1] - r[1, 2]) / s)
        elif k == 2:
            s = 2.0 * math.sqrt(max(1.0 + r[1, 1] - r[0, 0] - r[2, 2], 0.0))
            q = ((r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s,
                 (r[0, 2] - r[2, 0]) / s)
        else:
            s = 2.0 * math.sqrt(max(1.0 + r[2, 2] - r[0, 0] - r[1, 1], 0.0))
            q = ((r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s,
                 (r[1, 0] - r[0, 1]) / s)
        return cls(m[:3, 3], np.array(q))

    def matrix(self) -> FloatArray:
        """Return the 4x4 homogeneous matrix."""
        x, y, z, w = self.rotation.tolist()
        m = np.eye(4)
        m[:3, :3] = [[1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w),
                      2.0 * (x * z + y * w)],
                     [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z),
                      2.0 * (y * z - x * w)],
                     [2.0 * (x * z - y * w), 2.0 * (y * z + x * w),
                      1.0 - 2.0 * (x * x + y * y)]]
        m[:3, 3] = self.translation
        return m

    def __mul__(self, other: Transform) -> Transform:
        """Return the composition ``self * other`` (apply ``other`` first)."""
        if not isinstance(other, Transform):
            return NotImplemented
        q = self.rotation.tolist()
        moved = _rotate(q, other.translation.tolist())
        t = self.translation.tolist()
        return Transform._of((t[0] + moved[0], t[1] + moved[1], t[2] + moved[2]),
                             _quaternion_product(q, other.rotation.tolist()))

    def inverse(self) -> Transform:
        """Return the inverse transform."""
        x, y, z, w = self.rotation.tolist()
        conj = (-x, -y, -z, w)
        moved = _rotate(conj, self.translation.tolist())
        return Transform._of((-moved[0], -moved[1], -moved[2]), conj)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Return points ``(3,)`` or ``(M, 3)`` mapped by the transform (same shape)."""
        p = np.asarray(points, dtype=float)
        r = self.matrix()[:3, :3]
        return p @ r.T + self.translation

    def apply_2d(self, points: ArrayLike) -> FloatArray:
        """
        Return planar points ``(M, 2)`` (z = 0) mapped in 3-D, then projected on z = 0.

        ``(2,)`` in gives ``(2,)`` out.
        """
        p = np.asarray(points, dtype=float)
        xyz = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
        return self.apply(xyz)[..., :2]

    def to_2d(self) -> tuple[float, float, float]:
        """
        Return the planar pose ``(x, y, yaw)`` of the transform.

        ``yaw`` is the heading of the frame's x-axis projected on the plane, so a frame
        rolled over (a sensor mounted upside down) keeps its heading; a frame whose x-axis
        points straight up or down has no heading: NaN.
        """
        ax, ay, _ = _rotate(self.rotation.tolist(), (1.0, 0.0, 0.0))
        yaw = math.atan2(ay, ax) if math.hypot(ax, ay) > _MIN_PLANAR_AXIS else math.nan
        return float(self.translation[0]), float(self.translation[1]), yaw

    def pose_2d(self, pose: ArrayLike) -> FloatArray:
        """Return the planar pose ``[x, y, yaw]`` given in the source frame, in the target."""
        x, y, yaw = np.asarray(pose, dtype=float).reshape(3).tolist()
        return np.array((self * Transform.from_2d(x, y, yaw)).to_2d())


_IDENTITY = Transform()


def slerp(a: Transform, b: Transform, fraction: float) -> Transform:
    """
    Return the transform ``fraction`` of the way from ``a`` (0) to ``b`` (1).

    Translation is interpolated linearly, rotation by spherical linear interpolation along
    the shorter arc (``q`` and ``-q`` are the same rotation).
    """
    s = float(fraction)
    t = [ca + s * (cb - ca) for ca, cb in zip(a.translation.tolist(), b.translation.tolist())]
    qa = a.rotation.tolist()
    qb = b.rotation.tolist()
    dot = qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2] + qa[3] * qb[3]
    if dot < 0.0:
        qb = [-c for c in qb]
        dot = -dot
    if dot > 1.0 - 1e-12:
        # Nearly the same rotation: linear interpolation (normalized by Transform).
        q = [ca + s * (cb - ca) for ca, cb in zip(qa, qb)]
    else:
        theta = math.acos(min(dot, 1.0))
        sin_theta = math.sin(theta)
        wa = math.sin((1.0 - s) * theta) / sin_theta
        wb = math.sin(s * theta) / sin_theta
        q = [wa * ca + wb * cb for ca, cb in zip(qa, qb)]
    return Transform._of(t, q)


@dataclass(frozen=True)
class LookupResult:
    """
    The answer of ``TransformBuffer.lookup``.

    ``transform`` is ``T_target_source`` (None on error); ``error`` is '' when the lookup
    succeeded, else a sentence naming the frames and the edge at fault; ``stamp`` is the
    time of the answer (the asked time, or the oldest latest stamp of the dynamic edges
    on the chain; None for a chain of static edges only).
    """

    transform: Transform | None
    error: str = ''
    stamp: float | None = None

    @property
    def ok(self) -> bool:
        """Return whether the lookup succeeded."""
        return not self.error


class _Edge:
    """One parent -> child edge: a static transform, or a time-sorted dynamic history."""

    __slots__ = ('parent', 'static', 'stamps', 'transforms')

    def __init__(self, parent: str, static: bool, max_entries: int) -> None:
        self.parent = parent
        self.static = static
        self.stamps: deque[float] = deque(maxlen=1 if static else max_entries)
        self.transforms: deque[Transform] = deque(maxlen=1 if static else max_entries)

    def add(self, stamp: float, transform: Transform, history_s: float) -> None:
        stamps = self.stamps
        if not stamps or stamp > stamps[-1]:
            stamps.append(stamp)
            self.transforms.append(transform)
        elif self.static:
            stamps[-1] = stamp
            self.transforms[-1] = transform
        else:
            i = bisect_left(stamps, stamp)
            if stamps[i] == stamp:
                self.transforms[i] = transform
            elif len(stamps) < (stamps.maxlen or 0):
                stamps.insert(i, stamp)
                self.transforms.insert(i, transform)
            elif i > 0:
                # Full: the oldest entry makes room for an older-than-latest stamp.
                stamps.popleft()
                self.transforms.popleft()
                stamps.insert(i - 1, stamp)
                self.transforms.insert(i - 1, transform)
            else:
                return  # older than all of a full history: nothing to keep
        # Keep history_s of history before the latest stamp (at least two entries).
        oldest = stamps[-1] - history_s
        while len(stamps) > 2 and stamps[1] <= oldest:
            stamps.popleft()
            self.transforms.popleft()

    def at(self, time: float | None) -> Transform | str:
        """Return the transform at ``time`` (latest when None), or why it has none."""
        if self.static or time is None:
            return self.transforms[-1]
        stamps = self.stamps
        if time > stamps[-1] or time < stamps[0]:
            return (f'time {time:.9f} s is outside its history '
                    f'[{stamps[0]:.9f}, {stamps[-1]:.9f}] s')
        i = bisect_left(stamps, time)
        if stamps[i] == time:
            return self.transforms[i]
        t0, t1 = stamps[i - 1], stamps[i]
        return slerp(self.transforms[i - 1], self.transforms[i], (time - t0) / (t1 - t0))


class TransformBuffer:
    """
    The TF tree of ``/tf`` and ``/tf_static`` with a short history per dynamic edge.

    ``add`` is O(1) amortized for a transform newer than its edge's latest (the usual
    case); ``lookup`` walks the chain (a few edges) and composes it in 3-D.

    ``transform_timeout`` (s): a dynamic edge whose latest stamp is more than this older
    than ``now`` is stale. ``history_s`` (s) and ``max_entries`` bound each dynamic edge's
    history.
    """

    def __init__(self, transform_timeout: float = 1.0, history_s: float = 10.0,
                 max_entries: int = 1000) -> None:
        if not (math.isfinite(transform_timeout) and transform_timeout > 0.0):
            raise ValueError(f'transform_timeout: must be > 0 s, got {transform_timeout!r}')
        if not (math.isfinite(history_s) and history_s >= 0.0):
            raise ValueError(f'history_s: must be >= 0 s, got {history_s!r}')
        if int(max_entries) < 2:
            raise ValueError(f'max_entries: must be >= 2, got {max_entries!r}')
        self.transform_timeout = float(transform_timeout)
        self.history_s = float(history_s)
        self.max_entries = int(max_entries)
        self._edges: dict[str, _Edge] = {}  # child -> its edge from its parent
        self._frames: set[str] = set()

    def frames(self) -> set[str]:
        """Return every frame named by an edge."""
        return set(self._frames)

    def parent(self, frame: str) -> str | None:
        """Return the parent of ``frame`` (None for a root or an unknown frame)."""
        edge = self._edges.get(frame)
        return edge.parent if edge is not None else None

    def clear(self) -> None:
        """Forget every transform."""
        self._edges.clear()
        self._frames.clear()

    def add(self, parent: str, child: str, stamp: float, transform: Transform,
            static: bool = False) -> str:
        """
        Add ``T_parent_child`` at ``stamp`` (s); return '' or why it was refused.

        A child with a new parent is re-parented (its old edge and history dropped); an edge
        that changes between static and dynamic starts afresh. Refused: empty frame names,
        a frame its own parent, a non-finite stamp, an edge that would close a loop.
        """
        parent = parent.lstrip('/')
        child = child.lstrip('/')
        if not parent or not child:
            return f'transform {parent!r} -> {child!r}: empty frame name'
        if parent == child:
            return f'transform {parent!r} -> {child!r}: a frame cannot be its own parent'
        stamp = float(stamp)
        if not math.isfinite(stamp):
            return f'transform {parent!r} -> {child!r}: non-finite stamp {stamp!r}'
        edge = self._edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            ancestor: str | None = parent
            while ancestor is not None:
                if ancestor == child:
                    return (f'transform {parent!r} -> {child!r}: refused, {child!r} is '
                            f'already an ancestor of {parent!r} (it would close a loop)')
                ancestor = self.parent(ancestor)
            edge = _Edge(parent, bool(static), self.max_entries)
            self._edges[child] = edge
            self._frames.add(parent)
            self._frames.add(child)
        edge.add(stamp, transform, self.history_s)
        return ''

    def _chain(self, frame: str) -> list[str]:
        """Return ``frame`` and its ancestors, up to the root."""
        chain = [frame]
        edge = self._edges.get(frame)
        while edge is not None:
            chain.append(edge.parent)
            edge = self._edges.get(edge.parent)
        return chain

    def lookup(self, target_frame: str, source_frame: str, time: float | None = None,
               now: float | None = None) -> LookupResult:
        """
        Return ``T_target_source`` (maps points in ``source_frame`` to ``target_frame``).

        ``time`` (s) interpolates every dynamic edge at that time (None: each edge's
        latest). ``now`` (s), when given, makes a dynamic edge of the chain whose latest
        stamp is older than ``now - transform_timeout`` an error (future stamps are fine).
        """
        target = target_frame.lstrip('/')
        source = source_frame.lstrip('/')
        for name, frame in (('target', target), ('source', source)):
            if frame not in self._frames:
                known = ', '.join(sorted(self._frames)) or 'none'
                return LookupResult(None, f'{name} frame {frame!r} is unknown to TF '
                                          f'(known frames: {known})')
        if target == source:
            return LookupResult(_IDENTITY, '', time)
        up_source = self._chain(source)
        up_target = self._chain(target)
        in_target = set(up_target)
        common = next((f for f in up_source if f in in_target), None)
        if common is None:
            return LookupResult(
                None, f'no TF chain from {source!r} to {target!r}: they are in different '
                      f'trees (roots {up_source[-1]!r} and {up_target[-1]!r})')
        stamps: list[float] = []
        halves = []
        for chain in (up_source, up_target):
            # T_common_frame, composed from the common ancestor down to the frame.
            total: Transform | None = None
            for child in chain[:chain.index(common)]:
                edge = self._edges[child]
                what = f'TF edge {edge.parent!r} -> {child!r}'
                if not edge.static:
                    latest = edge.stamps[-1]
                    if now is not None and now - latest > self.transform_timeout:
                        return LookupResult(
                            None, f'{what} (on the chain {source!r} -> {target!r}) is '
                                  f'stale: last update {now - latest:.3f} s ago, more than '
                                  f'transform_timeout = {self.transform_timeout:g} s')
                    stamps.append(latest)
                step = edge.at(time)
                if isinstance(step, str):
                    return LookupResult(
                        None, f'{what} (on the chain {source!r} -> {target!r}): {step}')
                total = step if total is None else step * total
            halves.append(_IDENTITY if total is None else total)
        stamp = time if time is not None else (min(stamps) if stamps else None)
        return LookupResult(halves[1].inverse() * halves[0], '', stamp)

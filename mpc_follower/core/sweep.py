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
The sweep geometry of the collision check: the way, the swept disc and the swept polygon.

The way (``build_way``, ``Way``) is the MPC's predicted poses continued by the reference's
out to a length, held about the robot's position. Obstacle points q (2, K) are relative to
the way's first center, in odometry axes.

Disc footprint (``disc_contact``): the distance from each point to the polyline of centers
(segment distances) is compared with ``robot_radius + collision_margin``: the swept disc is
checked exactly, and the first contact is solved on its segment, so the free distance is
exact along the polyline.

Polygon footprint (``PolygonSweep``, the convex hull of the Nav2 polygon): the way is sampled
so that no footprint point moves more than ``sample_spacing`` between samples; at each sample
the points are tested against the footprint's edges pushed out by ``collision_margin +
sample_spacing / 2`` (mitred corners). Every point of the sweep between two samples lies
within half a sample spacing of the footprint at one of them, and the mitred offset polygon
contains the round-cornered one, so the test is conservative (by at most half a sample
spacing, plus the mitre at the corners); the free distance is the arc length of the last
clear sample (conservative by a sample). A pose pair with no translation but a rotation
(turning in place) sweeps the footprint's circumscribed circle, whatever the angle.

Cost (a tick's budget): before the exact tests, cheap ones that only ever keep more points
pick the candidates: the way's box along its chord grown by the reach, then circles about
chunks of the way (disc), or boxes per chunk of the way that hold the checked polygon there
(polygon); the exact tests then run on the candidates alone, so the results are those of
testing every point. The disc's cost is the count of numpy calls on small arrays, more than
their arithmetic: the points are held as rows x and y, and the entries into the first
segment any point touches are solved first (in plain floats when few points touch it); every
point's first touched segment is solved only when a later segment could hold an earlier
entry.
"""

from __future__ import annotations

from functools import lru_cache
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.collision_config import CollisionConfig
from mpc_follower.core.footprint import ConvexPolygon

FloatArray = NDArray[np.float64]

# A pose pair turns in place when it translates less than this (m) and rotates more than
# _TURN (rad).
IN_PLACE = 1e-3
_TURN = 1e-3


class PolygonSweep:
    """The checked polygon (the footprint, edges pushed out by the inflation) along a way."""

    def __init__(self, cfg: CollisionConfig) -> None:
        """Sweep ``cfg``'s polygon footprint (``cfg.polygon`` must be set)."""
        self._cfg = cfg
        self.polygon = ConvexPolygon(cfg.polygon)
        # The checked (inflated, mitred) polygon's vertices in the base frame, their largest
        # distance from the base origin and their bounding box (x0, x1, y0, y1).
        mitre = _mitre(self.polygon, cfg.inflation)
        self._mitre_radius = float(np.hypot(mitre[:, 0], mitre[:, 1]).max())
        self._mitre_box = (float(mitre[:, 0].min()), float(mitre[:, 0].max()),
                           float(mitre[:, 1].min()), float(mitre[:, 1].max()))

    def candidates(self, way: Way, q: FloatArray) -> NDArray[np.int_]:
        """
        Return the indices of the points that may be inside the checked polygon at a sample.

        A superset: such a point is within the mitred polygon's radius of the sample (or in
        a turn in place's circle), so near the way, and in the box of the sample's chunk of
        the way; of them, those the circumscribed circle touches along the way.
        """
        cfg = self._cfg
        circle = (cfg.radius + cfg.collision_margin + IN_PLACE) * (1.0 + 1e-9)
        k = _near(way, q, max(self._mitre_radius * (1.0 + 1e-9), circle), circles=False)
        if not len(k):
            return k
        boxes = _chunk_boxes(way, self._mitre_box, self._mitre_radius, circle)
        k = k[_in_boxes(q[:, k], boxes)]
        if not len(k):
            return k
        # And, as the checked polygon's test leaves out its mitre beyond it: the points the
        # circumscribed circle touches along the way.
        reach = cfg.radius + cfg.collision_margin + cfg.sample_spacing
        return k[(_segment_d2(way, q[:, k]) < reach * reach).any(axis=0)]

    def contact(self, way: Way, q: FloatArray, p2: FloatArray) -> tuple[float, int, int]:
        """
        Return the first contact of the swept polygon with the points q (2, K), |q|^2 ``p2``.

        As ``disc_contact``: (arc length of the last clear sample, the way pose ending that
        sample's step, the point's index), or (inf, -1, -1).
        """
        cfg = self._cfg
        rho, infl = cfg.radius, cfg.inflation
        k = self.candidates(way, q)
        if not len(k):
            return math.inf, -1, -1
        xy, yaws, s, step, circle, _ = _samples(way.centers, way.yaw, way.s, rho,
                                                cfg.sample_spacing)
        normals, offsets = self.polygon.normals, self.polygon.offsets
        c, sn = np.cos(yaws), np.sin(yaws)
        # World-frame normals (E, S, 2) and offsets (E, S) of the checked polygon per sample.
        m = np.empty((len(normals), len(yaws), 2))
        m[:, :, 0] = normals[:, :1] * c - normals[:, 1:] * sn
        m[:, :, 1] = normals[:, :1] * sn + normals[:, 1:] * c
        h = m[:, :, 0] * xy[:, 0] + m[:, :, 1] * xy[:, 1] + (offsets + infl)[:, None]
        pq = np.ascontiguousarray(q[:, k].T)                  # (K, 2)
        vals = m.reshape(-1, 2) @ pq.T                          # (E * S, K)
        vals -= h.reshape(-1, 1)
        inside = np.maximum.reduce(vals.reshape(len(normals), len(yaws), -1), axis=0) <= 0.0
        rows = (~np.isnan(circle)).nonzero()[0]
        if len(rows):
            r = rho + cfg.collision_margin + circle[rows]
            dx = pq[:, 0] - xy[rows, :1]
            dy = pq[:, 1] - xy[rows, 1:]
            inside[rows] = dx * dx + dy * dy < (r * r)[:, None]
        rows_hit = inside.any(axis=1)
        if not rows_hit.any():
            return math.inf, -1, -1
        i = int(rows_hit.argmax())
        hit = int(k[int(inside[i].argmax())])
        return (float(s[i - 1]) if i > 0 else 0.0), int(step[i]), hit


def _in_boxes(q: FloatArray, boxes: tuple[FloatArray, ...]) -> NDArray[np.bool_]:
    """Return whether each point of q (2, K) lies in any of the boxes (_chunk_boxes)."""
    ux, uy, a_lo, a_hi, c_lo, c_hi = boxes
    qx, qy = q[0][:, None], q[1][:, None]
    a = qx * ux                                             # (K, C)
    a += qy * uy
    inside = a >= a_lo
    inside &= a <= a_hi
    c = qy * ux
    c -= qx * uy
    inside &= c >= c_lo
    inside &= c <= c_hi
    return inside.any(axis=1)


def _chunk_boxes(way: Way, box: tuple[float, float, float, float], radius: float,
                 circle: float) -> tuple[FloatArray, ...]:
    """
    Per chunk of ``_CHUNK`` segments of the way, a box that holds the checked polygon there.

    Returns the boxes' axes (C,) (the unit heading at the chunk's middle pose), and the
    lower and upper bounds (C,) of a point's along and across coordinates (about the way's
    first center). Along a chunk the centre stays in its vertices' hull and the yaw stays
    within ``a`` of the middle heading (the yaw is linear between poses), which moves a
    point of the polygon (``box``: its bounding box in the base frame; ``radius``: its
    largest distance from the origin) by at most ``a * radius``. A chunk with a turn in
    place also holds its circle (of radius at most ``circle``).
    """
    centers, yaw, s_way = way.centers, way.yaw, way.s
    if len(centers) == 1:
        centers = np.concatenate((centers, centers))
        yaw = np.concatenate((yaw, yaw))
        s_way = np.concatenate((s_way, s_way))
    segments = len(centers) - 1
    index, middle = _chunks(segments)
    dyaw = (yaw[1:] - yaw[:-1] + math.pi) % (2.0 * math.pi) - math.pi
    turned = np.empty(segments + 1)
    turned[0] = 0.0
    dyaw.cumsum(out=turned[1:])
    mid = turned[middle]
    alpha = np.abs(turned[index] - mid[:, None]).max(axis=1)
    heading = float(yaw[0]) + mid
    ux, uy = np.cos(heading), np.sin(heading)
    v = centers[index]                                      # (C, _CHUNK + 1, 2)
    along = v[:, :, 0] * ux[:, None] + v[:, :, 1] * uy[:, None]
    across = v[:, :, 1] * ux[:, None] - v[:, :, 0] * uy[:, None]
    slack = alpha * radius + 1e-9
    turn = (s_way[1:] - s_way[:-1] < IN_PLACE) & (np.abs(dyaw) > _TURN)
    turn = turn[np.minimum(index[:, :-1], segments - 1)].any(axis=1)
    x0, x1, y0, y1 = box
    a_lo = along.min(axis=1) + np.where(turn, np.minimum(x0 - slack, -circle), x0 - slack)
    a_hi = along.max(axis=1) + np.where(turn, np.maximum(x1 + slack, circle), x1 + slack)
    c_lo = across.min(axis=1) + np.where(turn, np.minimum(y0 - slack, -circle), y0 - slack)
    c_hi = across.max(axis=1) + np.where(turn, np.maximum(y1 + slack, circle), y1 + slack)
    return ux, uy, a_lo, a_hi, c_lo, c_hi


def _mitre(polygon: ConvexPolygon, inflation: float) -> FloatArray:
    """Return the vertices (P, 2) of the polygon with its edges pushed out by ``inflation``."""
    n = polygon.normals
    prev = np.roll(n, 1, axis=0)            # vertex i joins edge i - 1 and edge i
    return polygon.vertices + inflation * (prev + n) / \
        (1.0 + np.einsum('ij,ij->i', prev, n))[:, None]


def _arc(poses: FloatArray) -> FloatArray:
    """Return the arc length (n,) along the poses' positions from the first one."""
    s = np.empty(len(poses))
    s[0] = 0.0
    if len(poses) > 1:
        # On the flat poses (one-dimensional operations are the cheapest): x, y, yaw steps.
        flat = poses.reshape(-1)
        d = flat[3:] - flat[:-3]
        np.add.accumulate(np.hypot(d[0::3], d[1::3]), out=s[1:])
    return s


def _finite(a: FloatArray) -> bool:
    """Return whether every element is finite (a finite sum has finite terms)."""
    return math.isfinite(a.sum()) or bool(np.isfinite(a).all())


def build_way(predicted: ArrayLike, reference: ArrayLike | None,
              length: float) -> tuple[FloatArray, FloatArray, int, int]:
    """
    Return the way: poses (S+1, 3), their arc lengths, how many are predicted, and j0.

    The poses after the predicted ones are the reference's from index j0 on.
    """
    pred = np.asarray(predicted, dtype=float).reshape(-1, 3)
    if not len(pred) or not _finite(pred):
        raise ValueError('predicted: need at least the robot pose (x, y, yaw), all finite')
    s_pred = _arc(pred)
    n_pred = len(pred)
    s_end = float(s_pred[-1])
    if reference is None or s_end >= length:
        return pred, s_pred, n_pred, 0
    full = np.asarray(reference, dtype=float).reshape(-1, 3)
    # Only as much of the path as the way needs (a path may hold 100,000 poses): a window,
    # grown (to about the length its spacing needs) until it is long enough.
    n = 128
    while True:
        ref = full[:n]
        if not len(ref) or not _finite(ref):
            return pred, s_pred, n_pred, 0
        s_ref = _arc(ref)
        have = float(s_ref[-1])
        if n >= len(full) or have > s_end + length:
            break
        n = max(4 * n, int(1.25 * n * (s_end + length) / have) + 16) if have > 0.0 else 4 * n
    j0 = int(s_ref.searchsorted(s_end, side='right'))
    if j0 >= len(ref):
        return pred, s_pred, n_pred, 0
    (x0, y0, _), (x1, y1, _) = pred[-1].tolist(), ref[j0].tolist()
    gap = math.hypot(x1 - x0, y1 - y0)
    s_tail = s_ref[j0:] + (s_end + gap - float(s_ref[j0]))
    j1 = min(int(s_tail.searchsorted(length, side='left')) + 1, len(s_tail))
    return (np.concatenate((pred, ref[j0:j0 + j1])), np.concatenate((s_pred, s_tail[:j1])),
            n_pred, j0)


# Segments per chunk of the way in the candidate pre-pass (_near).
_CHUNK = 4


class Way:
    """The way about the robot: centers (S+1, 2) from the first, yaws, arc lengths, segments."""

    def __init__(self, xy: FloatArray, yaw: FloatArray, s: FloatArray) -> None:
        """Take the centers as rows x and y (2, S+1), their yaws and arc lengths (S+1,)."""
        self.xy, self.centers, self.yaw, self.s = xy, xy.T, yaw, s
        self._segments: tuple[FloatArray, ...] | None = None
        # The box along the chord: its sides' outward unit normals (4, 2) (ahead, behind,
        # left, right) and how far the centers reach along each (4, 1) (>= 0 as the first
        # center is the origin; at most the way's length).
        cx, cy = float(xy[0, -1]), float(xy[1, -1])
        norm = math.hypot(cx, cy)
        ex, ey = (cx / norm, cy / norm) if norm > 1e-6 else (1.0, 0.0)
        self.normals = np.array((ex, ey, -ex, -ey, -ey, ex, ey, -ex)).reshape(4, 2)
        self.extent = (self.normals @ xy).max(axis=1, keepdims=True)

    def segments(self) -> tuple[FloatArray, ...]:
        """Return the segments' starts x, y, directions x, y, |d|^2, 1 / |d|^2, s and ds."""
        if self._segments is None:
            xy, s = self.xy, self.s
            if len(s) == 1:
                xy, s = np.concatenate((xy, xy), axis=1), np.concatenate((s, s))
            # On the flat centers (x0 .. xS, y0 .. yS): the steps along x, one unused, along y.
            flat = xy.reshape(-1)
            d = flat[1:] - flat[:-1]
            n = len(s) - 1
            dd = d * d
            len2 = dd[:n] + dd[n + 1:]
            # Segments shorter than 1e-12 m count as points (1 / len2 would overflow).
            inv = (len2 > 1e-24) / np.maximum(len2, 1e-24)
            # As columns (S, 1), to broadcast against the points along rows (S, K).
            self._segments = (xy[0, :-1, None], xy[1, :-1, None], d[:n, None], d[n + 1:, None],
                              len2, inv[:, None], s[:-1], s[1:] - s[:-1])
        return self._segments


def _near(way: Way, q: FloatArray, reach: float, circles: bool = True) -> NDArray[np.int_]:
    """
    Return the indices of the points q (2, K) that may lie within ``reach`` of the polyline.

    A superset: the way's centers and the points ``q`` are relative to the first center. A
    point within reach of the polyline is within reach of one of its segments, so (1) in the
    polyline's box along its chord grown by reach (projections onto unit normals shorten
    distances), and (2) within (radius + reach) of the centre of any circle that holds the
    segment (the triangle inequality): one circle about the middle vertex of each chunk of
    ``_CHUNK`` segments, when many points are left (and ``circles``).
    """
    # Grown by 1e-9 of the reach and of the way's length, for rounding.
    bound = way.extent + (reach + (reach + float(way.s[-1])) * 1e-9 + 1e-12)
    k = (way.normals @ q <= bound).all(axis=0).nonzero()[0]
    segments = len(way.centers) - 1
    if not circles or segments <= 2 * _CHUNK or len(k) * segments <= 2000:
        return k
    index, middle = _chunks(segments)
    centers = way.centers
    c = centers[middle]                                     # (C, 2)
    dv = centers[index] - c[:, None, :]                     # (C, _CHUNK + 1, 2)
    r = np.sqrt(np.einsum('ijk,ijk->ij', dv, dv).max(axis=1)) + reach
    qk = q.take(k, axis=1)
    dx = qk[0] - c[:, :1]                                   # (C, K)
    dy = qk[1] - c[:, 1:]
    dx *= dx
    dy *= dy
    dx += dy
    return k[(dx <= (r * r * (1.0 + 1e-9) + 1e-18)[:, None]).any(axis=0)]


@lru_cache(maxsize=64)
def _chunks(segments: int) -> tuple[NDArray[np.int_], NDArray[np.int_]]:
    """Return the vertex indices (C, _CHUNK + 1) of each chunk of the way, and its middle."""
    first = np.arange(0, segments, _CHUNK)
    index = np.minimum(first[:, None] + np.arange(_CHUNK + 1), segments)
    middle = np.minimum(first + _CHUNK // 2, segments)
    index.flags.writeable = False
    middle.flags.writeable = False
    return index, middle


def _segment_terms(way: Way, q: FloatArray) -> tuple[FloatArray, ...]:
    """Offsets (S, K) of points q (2, K) from each segment start, w.d, and d(q, segment)^2."""
    ax, ay, dx, dy, _, inv, _, _ = way.segments()
    wx = q[0] - ax                                          # (S, K)
    wy = q[1] - ay
    wd = wx * dx
    wd += wy * dy
    t = wd * inv
    np.maximum(t, 0.0, out=t)
    np.minimum(t, 1.0, out=t)
    ex = t * dx
    np.subtract(wx, ex, out=ex)
    t *= dy
    np.subtract(wy, t, out=t)
    ex *= ex
    t *= t
    ex += t
    return wx, wy, wd, ex


def _segment_d2(way: Way, q: FloatArray) -> FloatArray:
    """Return the squared distances (S, K) from the points q (2, K) to the way's segments."""
    return _segment_terms(way, q)[-1]


def disc_contact(way: Way, q: FloatArray, p2: FloatArray,
                 reach: float) -> tuple[float, int, int]:
    """
    First contact of a disc of radius ``reach`` swept along the way's centers.

    The points ``q`` (2, K) are relative to the first center, ``p2`` their squared norms.
    Returns (arc length, index of the pose ending the step, index of the point), or
    (inf, -1, -1). The contact is solved exactly on its segment: for each point, on the
    first segment that comes within reach of it; the first contact is the least of them
    (the first point of the least).
    """
    k = _near(way, q, reach)
    if not len(k):
        return math.inf, -1, -1
    r2 = reach * reach
    if len(way.centers) == 1:
        # A single pose: the disc where the robot stands.
        inside = (p2[k] < r2).nonzero()[0]
        return (0.0, 0, int(k[inside[0]])) if len(inside) else (math.inf, -1, -1)
    terms = _segment_terms(way, q.take(k, axis=1))
    hit = terms[-1] < r2                                    # (S, K)
    first = int(hit.argmax())
    m = first // len(k)
    if not hit[m, first % len(k)]:
        return math.inf, -1, -1
    # The first segment any point touches (m): when few points touch it, they are solved
    # one by one. Any other point is first touched on a later segment, so entered at or
    # after that segment's start: if one of the few is entered before every later segment
    # starts, it is the first contact.
    rows = hit[m].nonzero()[0]
    if len(rows) <= _FEW:
        s, step, row = _first_entry(way, terms, rows, m, r2)
        s0 = way.segments()[6]
        if m + 1 == len(s0) or s < s0[m + 1:].min():
            return s, step, int(k[row])
    rows = hit.any(axis=0).nonzero()[0]
    seg = hit[:, rows].argmax(axis=0)
    s, c = _entries(way, terms, rows, seg, r2)
    i = int(s.argmin())
    return float(s[i]), int(seg[i]) + (0 if c[i] < 0.0 else 1), int(k[rows[i]])


# At most this many points touching the first touched segment are solved one by one.
_FEW = 16


def _entries(way: Way, terms: tuple[FloatArray, ...], rows: NDArray[np.int_],
             seg: NDArray[np.int_], r2: float) -> tuple[FloatArray, FloatArray]:
    """
    Return where the disc enters each segment ``seg`` toward the points ``rows`` (arc length).

    And |w|^2 - r^2 (< 0: in contact at the segment's start). ``terms``: _segment_terms.
    """
    wx, wy, wd, _ = terms
    wxs, wys, wds = wx[seg, rows], wy[seg, rows], wd[seg, rows]
    c = wxs * wxs
    c += wys * wys
    c -= r2
    _, _, _, _, len2, _, s0, ds = way.segments()
    # Entry parameter on the segment: the smaller root of |w - t d| = reach, written
    # (|w|^2 - r^2) / (w.d + root) (no cancellation); 0 if the disc is in contact already
    # (c < 0). A segment hit from outside has w.d > 0.
    root = wds * wds
    root -= len2[seg] * c
    np.maximum(root, 0.0, out=root)
    np.sqrt(root, out=root)
    root += wds
    t_in = np.maximum(c, 0.0)
    t_in /= np.maximum(root, 1e-300, out=root)
    np.minimum(t_in, 1.0, out=t_in)
    t_in *= ds[seg]
    t_in += s0[seg]
    return t_in, c


def _first_entry(way: Way, terms: tuple[FloatArray, ...], rows: NDArray[np.int_], m: int,
                 r2: float) -> tuple[float, int, int]:
    """
    Return the first entry into segment ``m`` toward the points ``rows``: _entries, in floats.

    The same operations, one point at a time: (arc length, way pose ending the step, row).
    """
    wx, wy, wd, _ = terms
    _, _, _, _, len2, _, s0, ds = way.segments()
    length2, start, span = float(len2[m]), float(s0[m]), float(ds[m])
    best = (math.inf, -1, -1)
    wx, wy, wd = wx[m].tolist(), wy[m].tolist(), wd[m].tolist()
    for row in rows.tolist():
        x, y, w = wx[row], wy[row], wd[row]
        c = x * x + y * y - r2
        root = w * w - length2 * c
        root = math.sqrt(root if root > 0.0 else 0.0) + w
        t_in = (c if c > 0.0 else 0.0) / (root if root > 1e-300 else 1e-300)
        s = (t_in if t_in < 1.0 else 1.0) * span + start
        if s < best[0]:
            best = (s, m + (0 if c < 0.0 else 1), row)
    return best


def _samples(centers: FloatArray, yaw: FloatArray, s_way: FloatArray, rho: float,
             spacing: float
             ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int_], FloatArray,
                        NDArray[np.int_]]:
    """
    Sample the way so that no footprint point moves more than ``spacing`` between samples.

    Returns positions (S, 2), yaws (S,), arc lengths (S,), the way pose ending each sample's
    step (S,), per sample the circle slack (m): NaN for a polygon sample, else the end of a
    turn in place, whose check is the circumscribed circle grown by the step's translation;
    and how many samples each of the way's steps holds.
    """
    dp = np.diff(centers, axis=0)
    dyaw = (np.diff(yaw) + math.pi) % (2.0 * math.pi) - math.pi
    trans = s_way[1:] - s_way[:-1]
    turn = (trans < IN_PLACE) & (np.abs(dyaw) > _TURN)
    n = np.where(turn, 1, np.maximum(1, np.ceil((trans + rho * np.abs(dyaw)) / spacing)))
    n = n.astype(int)
    step = np.repeat(np.arange(len(dp)), n)
    f = (np.arange(len(step)) - np.repeat(np.cumsum(n) - n, n) + 1.0) / n[step]
    xy = np.concatenate([centers[:1], centers[step] + f[:, None] * dp[step]])
    yaws = np.concatenate([yaw[:1], yaw[step] + f * dyaw[step]])
    s = np.concatenate([s_way[:1], s_way[step] + f * trans[step]])
    circle = np.concatenate([[np.nan], np.where(turn[step], trans[step], np.nan)])
    return xy, yaws, s, np.concatenate([[0], step + 1]), circle, n

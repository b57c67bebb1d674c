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
Tracking metrics of a driven trajectory against a path polyline (pure numpy).

Conventions: a cross-track error is the distance from a point to the nearest point of the
path polyline (the minimum over *all* segments, so self-crossing paths are handled), signed
positive when the point lies to the left of the path's direction of travel. The heading error
is ``wrap(yaw - path_yaw)`` with ``path_yaw`` the path's tangent (or, for an (M, 3) path, its
given yaw, interpolated) at a projection that follows the progress along the path, so that a
robot crossing a figure-eight's junction is compared with its own branch.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.model import wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Upper bound on the number of floats of the largest temporary array (memory safety).
_WORK_ELEMENTS = 1 << 21


@dataclass(frozen=True)
class PathProjection:
    """
    Projections of points onto a path polyline.

    ``distance`` (K,) signed distance (+ left of the path), ``segment`` (K,) index of the
    segment holding the nearest point, ``fraction`` (K,) position on it in [0, 1],
    ``progress`` (K,) arc length of the nearest point from the path start (m) and ``yaw`` (K,)
    the path's direction (rad) there.
    """

    distance: FloatArray
    segment: IntArray
    fraction: FloatArray
    progress: FloatArray
    yaw: FloatArray


@dataclass(frozen=True)
class TrackingErrors:
    """Per-sample errors: signed ``cross_track`` (m), ``heading`` (rad), ``progress`` (m)."""

    cross_track: FloatArray
    heading: FloatArray
    progress: FloatArray
    path_length: float


@dataclass(frozen=True)
class TrackingMetrics:
    """Summary of one run; times are seconds from the first sample, None when undefined."""

    samples: int
    duration: float
    path_length: float
    cross_track_rms: float
    cross_track_max: float
    heading_rms: float
    convergence_threshold: float
    convergence_time: Optional[float]
    cross_track_rms_converged: Optional[float]
    cross_track_max_converged: Optional[float]
    heading_rms_converged: Optional[float]
    goal_tolerance: float
    goal_reached: bool
    time_to_goal: Optional[float]
    final_distance_to_goal: float
    final_progress: float
    distance_travelled: float

    def as_dict(self) -> dict:
        """Return the fields as a plain dict (JSON-ready: floats, ints, bools, None)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class _Path:
    a: FloatArray       # (S, 2) segment starts
    d: FloatArray       # (S, 2) segment vectors (never zero)
    len2: FloatArray    # (S,) squared lengths
    s0: FloatArray      # (S,) arc length at segment starts
    yaw_a: FloatArray   # (S,) path yaw at segment starts
    dyaw: FloatArray    # (S,) wrapped yaw change along the segment
    vertex_tangent: FloatArray  # (S + 1, 2) unit tangent at each vertex (mean of neighbours)
    length: float


def _prepare(path: ArrayLike) -> _Path:
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f'path: expected shape (M, 2) or (M, 3), got {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ValueError('path: contains non-finite values')
    if p.shape[0] > 1:
        keep = np.concatenate([[True], np.any(np.diff(p[:, :2], axis=0) != 0.0, axis=1)])
        p = p[keep]
    if p.shape[0] < 2:
        raise ValueError('path: needs at least 2 distinct points')
    xy = p[:, :2]
    d = np.diff(xy, axis=0)
    len2 = np.einsum('ij,ij->i', d, d)
    seg_len = np.sqrt(len2)
    s0 = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    unit = d / seg_len[:, None]
    if p.shape[1] == 3:
        yaw_v = p[:, 2]
    else:
        seg_yaw = np.arctan2(d[:, 1], d[:, 0])
        yaw_v = np.concatenate([seg_yaw, seg_yaw[-1:]])
        # A segment's own direction, constant along it (no interpolation for (M, 2)).
        yaw_a = seg_yaw
        dyaw = np.zeros_like(seg_yaw)
    if p.shape[1] == 3:
        yaw_a = yaw_v[:-1]
        dyaw = wrap_angle(yaw_v[1:] - yaw_v[:-1])
    vt = np.vstack([unit[:1], unit[:-1] + unit[1:], unit[-1:]])
    norm = np.linalg.norm(vt, axis=1)
    # A reversal (cusp) makes the mean vanish: fall back to the incoming segment's direction.
    vt[1:-1][norm[1:-1] < 1e-9] = unit[:-1][norm[1:-1] < 1e-9]
    vt = vt / np.linalg.norm(vt, axis=1)[:, None]
    return _Path(a=xy[:-1], d=d, len2=len2, s0=s0, yaw_a=yaw_a, dyaw=dyaw,
                 vertex_tangent=vt, length=float(seg_len.sum()))


def _points(points: ArrayLike) -> FloatArray:
    q = np.asarray(points, dtype=float)
    if q.ndim != 2 or q.shape[1] < 2:
        raise ValueError(f'points: expected shape (K, 2) or (K, 3), got {q.shape}')
    return q[:, :2]


def _seg_dist2(q: FloatArray, a: FloatArray, d: FloatArray,
               len2: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Squared distance and fraction of points q (..., 2) to segments (a, d) (broadcast)."""
    rel = q - a
    t = np.clip((rel[..., 0] * d[..., 0] + rel[..., 1] * d[..., 1]) / len2, 0.0, 1.0)
    ex = rel[..., 0] - t * d[..., 0]
    ey = rel[..., 1] - t * d[..., 1]
    return ex * ex + ey * ey, t


def _nearest_global(q: FloatArray, pth: _Path) -> tuple[IntArray, FloatArray]:
    """Exact nearest segment of each point over all segments (block pruning, chunked)."""
    n_seg = pth.a.shape[0]
    k = q.shape[0]
    block = int(np.clip(int(math.sqrt(n_seg)), 8, 512))
    n_blk = -(-n_seg // block)
    idx = np.minimum(np.arange(n_blk * block).reshape(n_blk, block), n_seg - 1)
    ends = pth.a[idx] + pth.d[idx]
    lo = np.minimum(pth.a[idx].min(axis=1), ends.min(axis=1))          # (B, 2) bbox
    hi = np.maximum(pth.a[idx].max(axis=1), ends.max(axis=1))
    reps = pth.a[idx[:, [0, block // 2]]]                               # (B, 2, 2) on-path
    reps = np.concatenate([reps, ends[:, -1:]], axis=1)                 # (B, 3, 2)
    seg = np.empty(k, dtype=np.int64)
    frac = np.empty(k)
    chunk = max(1, _WORK_ELEMENTS // (3 * n_blk))
    for c0 in range(0, k, chunk):
        qc = q[c0:c0 + chunk]
        gap = np.maximum(lo[None] - qc[:, None], 0.0) + np.maximum(qc[:, None] - hi[None], 0.0)
        lower = np.einsum('kbi,kbi->kb', gap, gap)
        diff = qc[:, None, None, :] - reps[None]
        upper = np.einsum('kbri,kbri->kbr', diff, diff).min(axis=2)
        bound = upper.min(axis=1)
        pi, bi = np.nonzero(lower <= bound[:, None] * (1.0 + 1e-12))
        best_d = np.full(qc.shape[0], np.inf)
        best_s = np.zeros(qc.shape[0], dtype=np.int64)
        best_t = np.zeros(qc.shape[0])
        pchunk = max(1, _WORK_ELEMENTS // block)
        for p0 in range(0, pi.size, pchunk):
            pp, bb = pi[p0:p0 + pchunk], bi[p0:p0 + pchunk]
            sidx = idx[bb]                                              # (P, block)
            d2, t = _seg_dist2(qc[pp][:, None], pth.a[sidx], pth.d[sidx], pth.len2[sidx])
            j = np.argmin(d2, axis=1)
            rows = np.arange(pp.size)
            cd, cs, ct = d2[rows, j], sidx[rows, j], t[rows, j]
            # Per point: keep the smallest distance, ties to the lowest segment index.
            order = np.lexsort((cs, cd, pp))
            first = np.concatenate([[True], pp[order][1:] != pp[order][:-1]])
            sel = order[first]
            upd = (cd[sel] < best_d[pp[sel]]) | (
                (cd[sel] == best_d[pp[sel]]) & (cs[sel] < best_s[pp[sel]]))
            tgt = pp[sel][upd]
            best_d[tgt] = cd[sel][upd]
            best_s[tgt] = cs[sel][upd]
            best_t[tgt] = ct[sel][upd]
        seg[c0:c0 + chunk] = best_s
        frac[c0:c0 + chunk] = best_t
    return seg, frac


def _nearest_tracked(q: FloatArray, pth: _Path, seg_g: IntArray, frac_g: FloatArray,
                     window: float, relock: float) -> tuple[IntArray, FloatArray]:
    """
    Nearest segment searched near the previous sample's progress (monotone tracking).

    The first sample locks on the lowest-progress segment within ``relock`` of its nearest
    distance (a closed path's start, not its end). Later samples search arc lengths within
    ``window`` around the previous progress (widened by the distance moved); where that
    local best is more than ``relock`` farther than the global nearest point, the projection
    jumps to the global one.
    """
    k = q.shape[0]
    seg = seg_g.copy()
    frac = frac_g.copy()
    if k == 0:
        return seg, frac
    s_end = pth.s0 + np.sqrt(pth.len2)
    d2g, _ = _seg_dist2(q, pth.a[seg_g], pth.d[seg_g], pth.len2[seg_g])
    dg = np.sqrt(d2g)
    d2_all, t_all = _seg_dist2(q[0], pth.a, pth.d, pth.len2)
    near = np.nonzero(np.sqrt(d2_all) <= dg[0] + relock)[0]
    # Lowest-progress connected run of near segments: its own nearest segment.
    breaks = np.nonzero(np.diff(near) > 1)[0]
    run = near[:breaks[0] + 1] if breaks.size else near
    j = run[np.argmin(d2_all[run])]
    seg[0], frac[0] = j, t_all[j]
    prev_s = pth.s0[j] + frac[0] * (s_end[j] - pth.s0[j])
    for i in range(1, k):
        moved = float(np.hypot(*(q[i] - q[i - 1])))
        lo_i = np.searchsorted(s_end, prev_s - window - moved, side='left')
        hi_i = np.searchsorted(pth.s0, prev_s + window + moved, side='right')
        lo_i = min(lo_i, hi_i - 1)
        sl = slice(max(lo_i, 0), max(hi_i, 1))
        d2, t = _seg_dist2(q[i], pth.a[sl], pth.d[sl], pth.len2[sl])
        jj = int(np.argmin(d2))
        if math.sqrt(d2[jj]) <= dg[i] + relock:
            seg[i], frac[i] = sl.start + jj, t[jj]
        s = seg[i]
        prev_s = pth.s0[s] + frac[i] * (s_end[s] - pth.s0[s])
    return seg, frac


def _projection(q: FloatArray, pth: _Path, seg: IntArray, frac: FloatArray) -> PathProjection:
    foot = pth.a[seg] + frac[:, None] * pth.d[seg]
    off = q - foot
    dist = np.hypot(off[:, 0], off[:, 1])
    tangent = pth.d[seg] / np.sqrt(pth.len2[seg])[:, None]
    at_start = frac <= 0.0
    at_end = frac >= 1.0
    tangent[at_start] = pth.vertex_tangent[seg[at_start]]
    tangent[at_end] = pth.vertex_tangent[seg[at_end] + 1]
    side = tangent[:, 0] * off[:, 1] - tangent[:, 1] * off[:, 0]
    signed = np.where(side < 0.0, -dist, dist)
    progress = pth.s0[seg] + frac * np.sqrt(pth.len2[seg])
    yaw = wrap_angle(pth.yaw_a[seg] + frac * pth.dyaw[seg])
    return PathProjection(distance=signed, segment=seg, fraction=frac, progress=progress,
                          yaw=yaw)


def project_onto_path(points: ArrayLike, path: ArrayLike, track_progress: bool = False,
                      window: float = 1.0, relock: float = 0.5) -> PathProjection:
    """
    Project points (K, 2+) onto a path polyline (M, 2) or (M, 3) [x, y, yaw].

    Without ``track_progress`` each point goes to its nearest point over all segments (ties
    to the lowest arc length). With it, consecutive points are taken as a trajectory and
    follow the progress along the path (see the module docstring); ``window`` (m) is the arc
    length searched around the previous projection and ``relock`` (m) how much farther than
    the globally nearest point the tracked projection may be before it jumps there.
    Memory stays bounded (chunked) for any K and M. Raises ValueError on a bad path.
    """
    pth = _prepare(path)
    q = _points(points)
    seg, frac = _nearest_global(q, pth)
    if track_progress:
        seg, frac = _nearest_tracked(q, pth, seg, frac, window, relock)
    return _projection(q, pth, seg, frac)


def cross_track_errors(points: ArrayLike, path: ArrayLike, signed: bool = False) -> FloatArray:
    """
    Return the distance (K,) of each point (K, 2+) to the path polyline (M, 2+).

    The minimum over all segments, so correct on self-crossing paths. ``signed`` gives it
    the sign of the side: positive left of the path's direction of travel.
    """
    d = project_onto_path(points, path).distance
    return d if signed else np.abs(d)


def heading_errors(yaw: ArrayLike, path_yaw: ArrayLike) -> FloatArray:
    """Return ``yaw - path_yaw`` wrapped to [-pi, pi) (rad)."""
    return wrap_angle(np.asarray(yaw, dtype=float) - np.asarray(path_yaw, dtype=float))


def rms(values: ArrayLike) -> float:
    """Return the root mean square of the values; ValueError when there are none."""
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        raise ValueError('rms: no values')
    return float(np.sqrt(np.mean(v * v)))


def convergence_time(t: ArrayLike, errors: ArrayLike, threshold: float,
                     hold: float = 0.0) -> Optional[float]:
    """
    Return the first time t_c after which |error| stays below ``threshold``.

    "Stays" means for every sample in [t_c, t_c + hold], and that window must lie within the
    data (the last sample is at or after t_c + hold). Returns the time t_c itself (in the
    units of ``t``), or None if the error never settles like that. ``t`` must be
    non-decreasing.
    """
    tt = np.asarray(t, dtype=float).ravel()
    e = np.abs(np.asarray(errors, dtype=float).ravel())
    if tt.shape != e.shape:
        raise ValueError(f'convergence_time: t {tt.shape} and errors {e.shape} differ')
    if tt.size == 0:
        return None
    ok = e < threshold
    # Sample i qualifies if it is ok, the next bad sample comes after t_i + hold (or never)
    # and the data reach t_i + hold.
    nxt = np.searchsorted(np.nonzero(~ok)[0], np.arange(tt.size), side='left')
    bad_t = np.append(tt[~ok], np.inf)[nxt]
    qualifies = ok & (bad_t > tt + hold) & (tt[-1] >= tt + hold)
    idx = np.nonzero(qualifies)[0]
    return float(tt[idx[0]]) if idx.size else None


def tracking_errors(poses: ArrayLike, path: ArrayLike, window: float = 1.0,
                    relock: float = 0.5) -> TrackingErrors:
    """
    Return per-sample errors of a trajectory of poses (K, 3) [x, y, yaw] against a path.

    The cross-track error is the signed minimum distance over all segments; the heading
    error and progress come from the progress-tracking projection (see
    ``project_onto_path``).
    """
    q = np.asarray(poses, dtype=float)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f'poses: expected shape (K, 3), got {q.shape}')
    pth = _prepare(path)
    seg, frac = _nearest_global(q[:, :2], pth)
    glob = _projection(q[:, :2], pth, seg, frac)
    seg_t, frac_t = _nearest_tracked(q[:, :2], pth, seg, frac, window, relock)
    tracked = _projection(q[:, :2], pth, seg_t, frac_t)
    return TrackingErrors(cross_track=glob.distance, heading=heading_errors(q[:, 2], tracked.yaw),
                          progress=tracked.progress, path_length=pth.length)


def metrics_from_errors(t: ArrayLike, poses: ArrayLike, errors: TrackingErrors,
                        goal: ArrayLike, convergence_threshold: float = 0.05,
                        convergence_hold: float = 2.0,
                        goal_tolerance: float = 0.1) -> TrackingMetrics:
    """Summarize per-sample errors (see ``tracking_metrics`` for the meaning of the fields)."""
    tt = np.asarray(t, dtype=float).ravel()
    q = np.asarray(poses, dtype=float)
    k = tt.size
    if k == 0 or q.shape[0] != k or errors.cross_track.shape[0] != k:
        raise ValueError(f'tracking metrics: need K > 0 samples of t ({k}), poses '
                         f'({q.shape[0]}) and errors ({errors.cross_track.shape[0]}) alike')
    if np.any(np.diff(tt) < 0.0):
        raise ValueError('t: must be non-decreasing')
    t_rel = tt - tt[0]
    cte = errors.cross_track
    t_c = convergence_time(t_rel, cte, convergence_threshold, convergence_hold)
    after = t_rel >= t_c if t_c is not None else np.zeros(k, dtype=bool)
    goal_xy = np.asarray(goal, dtype=float).ravel()[:2]
    to_goal = np.hypot(q[:, 0] - goal_xy[0], q[:, 1] - goal_xy[1])
    at_goal = (to_goal <= goal_tolerance) & (
        errors.progress >= errors.path_length - goal_tolerance)
    hit = np.nonzero(at_goal)[0]
    step = np.hypot(np.diff(q[:, 0]), np.diff(q[:, 1]))
    return TrackingMetrics(
        samples=int(k),
        duration=float(t_rel[-1]),
        path_length=float(errors.path_length),
        cross_track_rms=rms(cte),
        cross_track_max=float(np.max(np.abs(cte))),
        heading_rms=rms(errors.heading),
        convergence_threshold=float(convergence_threshold),
        convergence_time=t_c,
        cross_track_rms_converged=rms(cte[after]) if after.any() else None,
        cross_track_max_converged=float(np.max(np.abs(cte[after]))) if after.any() else None,
        heading_rms_converged=rms(errors.heading[after]) if after.any() else None,
        goal_tolerance=float(goal_tolerance),
        goal_reached=bool(hit.size),
        time_to_goal=float(t_rel[hit[0]]) if hit.size else None,
        final_distance_to_goal=float(to_goal[-1]),
        final_progress=float(errors.progress[-1]),
        distance_travelled=float(step.sum()),
    )


def tracking_metrics(t: ArrayLike, poses: ArrayLike, path: ArrayLike,
                     convergence_threshold: float = 0.05, convergence_hold: float = 2.0,
                     goal_tolerance: float = 0.1) -> TrackingMetrics:
    """
    Compute the tracking metrics of poses (K, 3) at times t (K,) (s) against a path.

    Cross-track RMS/max (m) overall and after convergence, heading error RMS (rad), the
    time to converge (the cross-track error stays below ``convergence_threshold`` for
    ``convergence_hold`` s, see ``convergence_time``), whether and when the goal (the path's
    last point) was reached (within ``goal_tolerance`` of it with the progress along the
    path within ``goal_tolerance`` of its end, so a closed path's start does not count), the
    final distance to it and the distance travelled (m).
    """
    p = np.asarray(path, dtype=float)
    errors = tracking_errors(poses, p)
    return metrics_from_errors(t, poses, errors, p[-1, :2], convergence_threshold,
                               convergence_hold, goal_tolerance)

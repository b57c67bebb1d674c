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
The four PNG figures of an analysis (matplotlib, imported when they are drawn).

The path with the driven trajectory, robot poses and the obstacles (every set the bag
holds, the last one darkest; or, without obstacle markers, the scans' returns, faintly) with
the pose of the minimum clearance; the tracking errors over time (the cross-track error in
cm, and its size in mm on a log scale, where the millimetres after convergence show beside
the transient); v and w as commanded (every command that is not zero in the time span)
against their bounds; and the solve-time histogram.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.raycast import box_corners
from mpc_follower.core.scan import transform_points
from mpc_follower.tools.analysis.clearance import pose_at
from mpc_follower.tools.analysis.load import BagData
from mpc_follower.tools.analysis.metrics import solve_times, Tracking, violation_masks

FloatArray = NDArray[np.float64]

PLOT_FILES = ('trajectory.png', 'tracking_error.png', 'commands.png', 'solve_time.png')
ROBOT_COLOUR = (0.25, 0.41, 0.88)   # the seed's robot markers
OBSTACLE_COLOUR = (0.55, 0.35, 0.2)
MAX_SCANS_DRAWN = 60


def _robot_triangle(x: float, y: float, yaw: float, size: float) -> FloatArray:
    """Return the corners (3, 2) of a triangle at (x, y) pointing along yaw."""
    local = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def write_plots(data: BagData, track: Tracking, document: Mapping[str, Any],
                out: Path) -> tuple[Path, ...]:
    """
    Write the four PNG figures of an analysis (``PLOT_FILES``) into ``out``; return them.

    ``document`` is the metrics document (its bounds and command rate are drawn).
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.patches import Circle, Polygon

    written = []
    t0 = float(track.t[0])
    t = track.t - t0
    m = track.metrics
    name = data.bag.name

    # 1. path, driven trajectory and robot poses.
    path = track.path
    xy = track.poses[:, :2]
    both = np.vstack([path[:, :2], xy])
    lo, hi = both.min(axis=0), both.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    width = float(np.clip(10.0 * span[0] / max(span[0], span[1]), 4.0, 12.0))
    height = float(np.clip(width * span[1] / span[0], 3.5, 9.0)) + 1.0
    fig, ax = plt.subplots(figsize=(width, height))
    ax.plot(path[:, 0], path[:, 1], 'r--', lw=1.5, label='path')
    ax.plot(xy[:, 0], xy[:, 1], '-', color=ROBOT_COLOUR, lw=1.2, label='driven trajectory')
    n_marks = 30
    # Small against the plot and against the spacing of the marks along the trajectory.
    size = min(0.02 * float(max(span)), 0.3 * max(m.distance_travelled, 1e-3) / n_marks)
    marks = np.unique(np.searchsorted(t, np.linspace(0.0, t[-1], n_marks)))
    for i in marks[marks < t.size]:
        x, y, yaw = track.poses[i]
        if np.all(np.isfinite([x, y, yaw])):
            ax.add_patch(Polygon(_robot_triangle(x, y, yaw, size), closed=True,
                                 facecolor=ROBOT_COLOUR, edgecolor='k', lw=0.5))
    ax.plot([], [], '>', color=ROBOT_COLOUR, mec='k', mew=0.5, ls='none',
            label=f'robot pose (every {t[-1] / max(n_marks - 1, 1):.1f} s)')
    ax.plot(*xy[0], 'o', color='tab:green', ms=7, label='start')
    _draw_world(ax, data, document, lo - 1.0, hi + 1.0)
    ax.add_patch(Circle(tuple(path[-1, :2]), m.goal_tolerance, fill=False, color='k', lw=1.0))
    ax.plot(*path[-1, :2], 'kx', ms=8, label=f'goal (tolerance {m.goal_tolerance:g} m)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, alpha=0.4)
    ax.set_title(f'{name}: cross-track RMS {m.cross_track_rms * 100:.1f} cm, '
                 f'max {m.cross_track_max * 100:.1f} cm; goal '
                 + (f'reached at {m.time_to_goal:.1f} s' if m.goal_reached else 'not reached'))
    ax.legend(loc='best', fontsize=8, framealpha=0.85)
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[0]))

    # 2. tracking errors over time: the cross-track error as it is (cm, the transient), its
    # size on a log scale (mm: the millimetres after convergence next to the transient's
    # centimetres), the heading error.
    fig, (ax1, ax_log, ax2) = plt.subplots(
        3, 1, figsize=(10, 8.5), sharex=True, gridspec_kw={'height_ratios': (1.0, 1.2, 1.0)})
    ax1.plot(t, track.cross_track * 100.0, color=ROBOT_COLOUR, lw=1.0,
             label='cross-track error (+ left of path)')
    thr = m.convergence_threshold * 100.0
    ax1.axhspan(-thr, thr, color='tab:green', alpha=0.12,
                label=f'convergence band (\u00b1{thr:g} cm)')
    size_mm = np.abs(track.cross_track) * 1000.0
    floor = _log_floor(size_mm)
    ax_log.plot(t, np.maximum(size_mm, floor), color=ROBOT_COLOUR, lw=0.8,
                label='|cross-track error|')
    ax_log.set_yscale('log')
    ax_log.axhline(thr * 10.0, color='tab:green', lw=1.0, alpha=0.6,
                   label=f'convergence threshold ({thr * 10.0:g} mm)')
    if m.cross_track_rms_converged is not None:
        rms_mm = m.cross_track_rms_converged * 1000.0
        ax_log.axhline(max(rms_mm, floor), color='k', ls='-.', lw=1.0,
                       label=f'RMS after convergence {rms_mm:.3g} mm')
    ax2.plot(t, np.degrees(track.heading), color='tab:orange', lw=1.0, label='heading error')
    for ax in (ax1, ax_log, ax2):
        if m.convergence_time is not None:
            ax.axvline(m.convergence_time, color='tab:green', ls=':', lw=1.2,
                       label=f'converged at {m.convergence_time:.1f} s')
        if m.time_to_goal is not None:
            ax.axvline(m.time_to_goal, color='k', ls='--', lw=1.0,
                       label=f'goal at {m.time_to_goal:.1f} s')
        ax.grid(True, alpha=0.4)
        ax.legend(loc='upper right', fontsize=8)
    # Above the settled millimetres and clear of the transient at the start.
    ax_log.legend(loc='upper center', fontsize=8, ncol=2)
    ax_log.grid(True, which='minor', alpha=0.15)
    ax1.set_ylabel('cross-track error [cm]')
    ax_log.set_ylabel('|cross-track error| [mm]')
    ax2.set_ylabel('heading error [deg]')
    ax2.set_xlabel(f'time [s] ({data.time_base}, from the start of the motion)')
    ax1.set_title(f'{name}: tracking error (RMS {m.cross_track_rms * 100:.2f} cm, heading RMS '
                  f'{math.degrees(m.heading_rms):.2f} deg)')
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[1]))

    # 3. commands against bounds.
    bounds = document['bounds']
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    tc = data.cmd_t - t0
    # Every command as it was sent, held until the next one, drawn over the bound lines (a
    # command at a bound stays visible on it); no y limits, so nothing is clipped.
    ax1.step(tc, data.cmd[:, 0], where='post', color=ROBOT_COLOUR, lw=1.0, label='v command',
             zorder=3)
    ax2.step(tc, data.cmd[:, 1], where='post', color='tab:purple', lw=1.0, label='w command',
             zorder=3)
    lines = ((ax1, bounds.get('max_linear_vel'), 'max_linear_vel'),
             (ax1, bounds.get('min_linear_vel'), 'min_linear_vel'),
             (ax2, bounds.get('max_angular_vel'), 'max_angular_vel'),
             (ax2, -bounds['max_angular_vel'] if bounds.get('max_angular_vel') is not None
              else None, '-max_angular_vel'))
    for ax, value, label in lines:
        if value is not None:
            ax.axhline(value, color='r', ls='--', lw=1.0, label=f'{label} = {value:.3g}')
    if data.cmd.size:
        masks = violation_masks(data.cmd, bounds)
        for ax, column, key in ((ax1, 0, 'linear'), (ax2, 1, 'angular')):
            bad = masks[key]
            if bad is not None and bad.any():
                ax.plot(tc[bad], data.cmd[bad, column], 'rx', ms=5,
                        label=f'beyond bounds ({int(bad.sum())})')
    else:
        ax1.text(0.5, 0.5, 'no commands in the bag', transform=ax1.transAxes, ha='center')
    ax1.set_ylabel('v [m/s]')
    ax2.set_ylabel('w [rad/s]')
    ax2.set_xlabel(f'time [s] ({data.time_base}, from the start of the motion)')
    ax2.set_xlim(*_command_span(tc, data.cmd, float(t[-1])))
    rate = document['commands']['rate_hz']
    known = (f'bounds from {bounds["source"]}' if bounds['source'] != 'unknown'
             else 'bounds unknown: see --max-linear-vel')
    ax1.set_title(f'{name}: velocity commands ('
                  + (f'{rate:.1f} Hz, ' if rate else '') + f'{known})')
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.4)
        ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[2]))

    # 4. solve-time histogram.
    solve = solve_times(data.diag_values) * 1e3
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if solve.size:
        ax.hist(solve, bins=60, range=(0.0, float(solve.max()) * 1.02), color=ROBOT_COLOUR,
                edgecolor='white', lw=0.5, label=f'{solve.size} ticks')
        ax.set_yscale('log')        # the tail of rare slow ticks stays visible
        for q, style in ((50.0, '-'), (99.0, '--')):
            value = float(np.percentile(solve, q))
            ax.axvline(value, color='k', ls=style, lw=1.0, label=f'p{q:g} = {value:.2f} ms')
        ax.legend(loc='upper right', fontsize=8)
    else:
        ax.text(0.5, 0.5, 'no solve_time in the diagnostics', transform=ax.transAxes,
                ha='center')
    ax.set_xlabel('solve time per controller tick [ms]')
    ax.set_ylabel('controller ticks (sampled by the diagnostics)')
    ax.grid(True, which='major', alpha=0.4)
    ax.set_title(f'{name}: histogram of MPC solve times (from /diagnostics)')
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[3]))
    return tuple(written)


def _draw_world(ax: Any, data: BagData, document: Mapping[str, Any], lo: FloatArray,
                hi: FloatArray) -> None:
    """Draw the obstacles (or scan returns within lo..hi), and the closest approach."""
    from matplotlib.patches import Circle, Polygon
    from mpc_follower.tools.units import format_quantity
    world = data.world
    sets = world.obstacle_sets
    for k, (_, obstacles) in enumerate(sets):
        last = k == len(sets) - 1
        style = {'facecolor': OBSTACLE_COLOUR, 'alpha': 0.6 if last else 0.15,
                 'edgecolor': 'k' if last else 'none', 'lw': 0.6}
        for x, y, r in obstacles.circles:
            ax.add_patch(Circle((x, y), r, **style))
        for box in obstacles.boxes:
            ax.add_patch(Polygon(box_corners(box), closed=True, **style))
    if any(len(o) for _, o in sets):
        ax.plot([], [], 's', color=OBSTACLE_COLOUR, alpha=0.6, ls='none',
                label='obstacles' + (f' ({len(sets)} sets, earlier ones faint)'
                                     if len(sets) > 1 else ''))
    elif world.scans and data.odom_t.size >= 2:
        pick = np.unique(np.linspace(0, len(world.scans) - 1, MAX_SCANS_DRAWN).astype(int))
        poses = pose_at(data.odom_t, data.poses, world.scan_t[pick])
        points = np.vstack([transform_points(world.scans[i], pose)
                            for i, pose in zip(pick, poses)] + [np.zeros((0, 2))])
        inside = np.all((points >= lo) & (points <= hi), axis=1)
        ax.plot(points[inside, 0], points[inside, 1], '.', color='0.35', ms=1.5, alpha=0.25)
        ax.plot([], [], '.', color='0.35', ms=6, ls='none',
                label=f'scan returns ({pick.size} of {len(world.scans)} scans)')
    near = document.get('clearance') or {}
    pose = near.get('min_clearance_pose')
    if pose is not None:
        ax.add_patch(Circle(tuple(pose[:2]), near['robot_radius'], fill=False, ls=':',
                            color='tab:red', lw=1.2))
        ax.plot([], [], 'o', mfc='none', mec='tab:red', ls='none',
                label='closest approach (clearance '
                      f'{format_quantity(document["min_clearance"], "m")})')


def _command_span(tc: FloatArray, cmd: FloatArray, end: float) -> tuple[float, float]:
    """
    Return the time axis (s) of the command plot, with a margin.

    The tracked span ``0..end``, widened to every command that is not zero and the zero that
    ended the last of them (the zeros sent while waiting for the path are left out).
    """
    lo, hi = 0.0, end
    moving = np.any(cmd != 0.0, axis=1) if cmd.size else np.zeros(0, dtype=bool)
    if moving.any():
        lo, hi = min(lo, float(tc[moving][0])), max(hi, float(tc[moving][-1]))
        following = np.flatnonzero(moving)[-1] + 1   # the zero that ended the last one
        if following < tc.size:
            hi = max(hi, float(tc[following]))
    margin = 0.02 * (hi - lo) + 0.5
    return lo - margin, hi + margin


def _log_floor(values: FloatArray) -> float:
    """Return the bottom of a log axis for ``values`` >= 0: their smallest above 0, >= 1e-4."""
    positive = values[np.isfinite(values) & (values > 0.0)]
    return max(float(positive.min()) if positive.size else 1.0, 1e-4)


def _save(fig: Any, path: Path) -> Path:
    from matplotlib import pyplot as plt
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

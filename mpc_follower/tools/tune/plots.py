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
The figures of a study (matplotlib, imported when they are drawn).

* ``history.png``: every complete trial's score and the best so far (the defaults marked);
* ``pareto.png``: the trials' mean cross-track RMS against their jitter on straights, with
  the trials no other beats on both (the Pareto front of the two) joined, the defaults and
  the best marked;
* ``tracking.png``: one path (the first) on the nominal plant, before (defaults) and after
  (tuned): the robot's paths and the cross-track error over sim time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mpc_follower.core.closed_loop import ClosedLoopResult
from mpc_follower.core.metrics import cross_track_errors
from mpc_follower.tools.tune.sources import TunePath


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    return plt


def pareto_front(points: np.ndarray) -> np.ndarray:
    """Return the indices of the points (K, 2) that no other point beats in both columns."""
    keep = []
    for i, p in enumerate(points):
        beaten = np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1))
        if not beaten:
            keep.append(i)
    return np.array(keep, dtype=int)


def plot_history(study: Any, path: Path) -> None:
    """Draw the scores of the complete trials and the best so far."""
    from optuna.trial import TrialState
    trials = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)),
                    key=lambda t: t.number)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    n = [t.number for t in trials]
    v = [t.value for t in trials]
    ax.plot(n, v, '.', color='0.5', label='trial')
    ax.plot(n, np.minimum.accumulate(v), '-', color='C0', label='best so far')
    d = [t for t in trials if t.user_attrs.get('defaults')]
    if d:
        ax.plot([d[0].number], [d[0].value], 'o', color='C3', label='defaults')
    ax.set_yscale('log')
    ax.set_xlabel('trial')
    ax.set_ylabel('score (lower is better)')
    ax.set_title(f'study {study.study_name}: optimization history')
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pareto(study: Any, best_number: int, path: Path) -> None:
    """Draw cross-track RMS against jitter of every complete trial, and their front."""
    from optuna.trial import TrialState
    trials = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
              if 'cross_track_rms' in t.user_attrs]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    if trials:
        pts = np.array([[t.user_attrs['cross_track_rms'] * 1000.0, t.user_attrs['jitter']]
                        for t in trials])
        from matplotlib.colors import LogNorm
        ax.scatter(pts[:, 0], pts[:, 1], c=[t.value for t in trials], cmap='viridis_r',
                   norm=LogNorm(), s=16, label='trial (colour: score, log)')
        front = pareto_front(pts)
        front = front[np.argsort(pts[front, 0])]
        ax.plot(pts[front, 0], pts[front, 1], '-', color='C1', label='Pareto front')
        for t, p in zip(trials, pts):
            if t.user_attrs.get('defaults'):
                ax.plot(*p, 's', color='C3', ms=9, mfc='none', label='defaults')
            if t.number == best_number:
                ax.plot(*p, '*', color='C0', ms=14, label='best score')
        ax.set_xscale('log')
    ax.set_xlabel('cross-track RMS, mean over runs (mm)')
    ax.set_ylabel('turn-rate jitter on straights (rad/s²)')
    ax.set_title('tracking against smoothness')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_tracking(tpath: TunePath, before: ClosedLoopResult, after: ClosedLoopResult,
                  path: Path) -> None:
    """Draw one path's tracking with the defaults and with the tuned values."""
    plt = _pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5))
    p = tpath.points
    ax.plot(p[:, 0], p[:, 1], '-', color='0.6', lw=3, label='path')
    for result, name, colour in ((before, 'defaults', 'C3'), (after, 'tuned', 'C0')):
        s = result.states
        ax.plot(s[:, 0], s[:, 1], '-', color=colour, lw=1, label=name)
        e = cross_track_errors(s, p)
        ax2.plot(result.t, 1000.0 * e, '-', color=colour, label=name)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title(f'{tpath.name}, nominal plant')
    ax.legend()
    ax2.set_xlabel('sim time (s)')
    ax2.set_ylabel('cross-track error (mm)')
    ax2.set_yscale('symlog', linthresh=0.1)
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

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
A trial's objective: closed-loop runs on sim time, in-process, and one weighted score.

Each configuration runs on every path against every sampled plant (``closed_loop``, the
sim with the plant's drive train, 4 sim steps a tick; the controller is told what the
params file says). Per
run, measured on sim time (never the wall clock, so a score depends on the parameters and
the seed only):

* ``cross_track_rms``, ``cross_track_max`` (m): the robot's path against the path, every tick;
* ``goal_position`` (m), ``goal_heading`` (rad): where the run ended against the goal;
* ``time_to_goal`` (s): until the controller reported the goal (the whole run if never);
* ``jitter`` (rad/s^2): RMS rate of change of the commanded turn rate on straights (where
  the path turns less than 0.05 rad/m within 0.3 m either side), the wobble users see;
* ``jerk`` (m/s^3): RMS second difference of the commanded speed;
* ``cost``: mean solver iterations per tick times the horizon, a proxy of the work a tick
  does (OSQP's iterations each cost about N).

The score of a run is the weighted sum of each figure over its scale (``SCALES``: what counts
as acceptable; the goal tolerances, the path's time at the base ``desired_linear_vel``), plus
``UNREACHED_PENALTY`` when the goal was never reported. A path's score is the mean over the
plants averaged with the worst plant (robust to the interval, not tuned to one plant); the
trial's score is the mean over the paths. Lower is better.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.closed_loop import ClosedLoopResult, run_closed_loop
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.metrics import project_onto_path
from mpc_follower.core.model import wrap_angle
from mpc_follower.core.sim import SimParams
from mpc_follower.tools.tune.inputs import InputError
from mpc_follower.tools.tune.sources import TunePath

FloatArray = NDArray[np.float64]
TERMS = ('cross_track_rms', 'cross_track_max', 'goal_position', 'goal_heading',
         'time_to_goal', 'jitter', 'jerk', 'cost')
DEFAULT_WEIGHTS = {'cross_track_rms': 1.0, 'cross_track_max': 0.5, 'goal_position': 0.5,
                   'goal_heading': 0.25, 'time_to_goal': 0.5, 'jitter': 0.25, 'jerk': 0.1,
                   'cost': 0.05}
# Fixed scales (the goal tolerances and the path's time come from the base configuration).
SCALES = {'cross_track_rms': 0.01, 'cross_track_max': 0.05, 'jitter': 1.0, 'jerk': 10.0,
          'cost': 500.0}
UNREACHED_PENALTY = 10.0
STRAIGHT_CURVATURE = 0.05    # rad/m
STRAIGHT_WINDOW = 0.3        # m either side


@dataclass(frozen=True)
class RunFigures:
    """The figures of one run (see the module docstring)."""

    cross_track_rms: float
    cross_track_max: float
    goal_position: float
    goal_heading: float
    time_to_goal: float
    jitter: float
    jerk: float
    cost: float
    reached: bool
    score: float = math.nan


@dataclass(frozen=True)
class PathScore:
    """A configuration on one path: every plant's figures, and the path's score."""

    path: str
    runs: tuple[RunFigures, ...]
    score: float

    def mean(self, name: str) -> float:
        """Return the mean over the plants of one figure."""
        return float(np.mean([getattr(r, name) for r in self.runs]))

    def worst(self, name: str) -> float:
        """Return the largest over the plants of one figure."""
        return float(np.max([getattr(r, name) for r in self.runs]))

    @property
    def reached(self) -> int:
        """Return how many plants' runs reached the goal."""
        return sum(r.reached for r in self.runs)


@dataclass(frozen=True)
class Evaluation:
    """A configuration on every path: per path, and the score (lower is better)."""

    paths: tuple[PathScore, ...]
    score: float

    def summary(self) -> dict[str, float]:
        """Mean figures over every run, the worst cross-track max, and the score."""
        runs = [r for p in self.paths for r in p.runs]
        out = {name: float(np.mean([getattr(r, name) for r in runs])) for name in TERMS}
        out['worst_cross_track_max'] = float(max(r.cross_track_max for r in runs))
        out['reached'] = float(np.mean([r.reached for r in runs]))
        out['score'] = self.score
        return out


@dataclass(frozen=True)
class Objective:
    """What a trial is scored on: base configuration, paths, plants and term weights."""

    base: MpcConfig
    paths: tuple[TunePath, ...]
    plants: tuple[SimParams, ...]
    weights: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    substeps: int = 4      # sim steps a tick: a plant closer to continuous time

    def evaluate(self, cfg: MpcConfig, paths: Optional[Sequence[TunePath]] = None
                 ) -> Evaluation:
        """Run ``cfg`` on the paths (default: the tuning paths) and every plant; score it."""
        scored = []
        for p in self.paths if paths is None else paths:
            runs = tuple(self.score_run(p, cfg, run_path(cfg, p, plant, self.substeps))
                         for plant in self.plants)
            scores = [r.score for r in runs]
            combined = 0.5 * (float(np.mean(scores)) + float(np.max(scores)))
            scored.append(PathScore(p.name, runs, combined))
        return Evaluation(tuple(scored), float(np.mean([s.score for s in scored])))

    def score_run(self, path: TunePath, cfg: MpcConfig, result: ClosedLoopResult
                  ) -> RunFigures:
        """Return the figures of one run, with its score."""
        f = run_figures(path, cfg, result)
        scales = {**SCALES, 'goal_position': self.base.xy_goal_tolerance,
                  'goal_heading': self.base.yaw_goal_tolerance,
                  'time_to_goal': path.length / self.base.desired_linear_vel}
        score = sum(w * getattr(f, name) / scales[name] for name, w in self.weights.items())
        score += 0.0 if f.reached else UNREACHED_PENALTY
        return RunFigures(**{**f.__dict__, 'score': float(score)})


def parse_weight(text: str) -> tuple[str, float]:
    """Parse a ``--weight NAME=VALUE`` flag."""
    name, _, value = text.partition('=')
    try:
        w = float(value)
    except ValueError:
        w = math.nan
    if name not in TERMS or not math.isfinite(w) or w < 0.0:
        raise InputError(f'--weight {text!r}: expected NAME=VALUE >= 0, NAME one of '
                         f'{", ".join(TERMS)}')
    return name, w


def run_path(cfg: MpcConfig, path: TunePath, plant: SimParams, substeps: int = 4
             ) -> ClosedLoopResult:
    """Run ``cfg`` on ``path`` against ``plant`` (sim time) until the goal or the time out."""
    return run_closed_loop(cfg, path.points, path.start, path.duration(cfg.desired_linear_vel),
                           sim=plant, substeps=substeps, goal_yaw=path.goal_yaw)


def straight_mask(path: TunePath, states: FloatArray) -> NDArray[np.bool_]:
    """Return which states (K, 3) are on a straight part of the path (module docstring)."""
    p = path.points[:, :2]
    keep = np.concatenate([[True], np.any(np.diff(p, axis=0) != 0.0, axis=1)])
    p = p[keep]
    d = np.diff(p, axis=0)
    seg_len = np.hypot(d[:, 0], d[:, 1])
    s = np.concatenate([[0.0], np.cumsum(seg_len)])
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.concatenate([[0.0], np.abs(wrap_angle(np.diff(heading))), [0.0]])  # per vertex
    cum = np.cumsum(turn)
    proj = project_onto_path(states[:, :2], p, track_progress=True).progress
    lo = np.searchsorted(s, proj - STRAIGHT_WINDOW, side='left')
    hi = np.searchsorted(s, proj + STRAIGHT_WINDOW, side='right') - 1
    hi = np.maximum(hi, lo)
    turned = cum[hi] - np.where(lo > 0, cum[np.maximum(lo - 1, 0)], 0.0)
    return turned < STRAIGHT_CURVATURE * 2.0 * STRAIGHT_WINDOW


def run_figures(path: TunePath, cfg: MpcConfig, result: ClosedLoopResult) -> RunFigures:
    """Return a run's figures (unscored)."""
    m = result.metrics
    final = result.states[-1]
    heading = abs(float(wrap_angle(final[2] - path.goal_yaw))) if path.goal_yaw is not None \
        else 0.0
    cmds = result.commands
    dt = cfg.dt
    jitter = jerk = 0.0
    if cmds.shape[0] >= 2:
        dw = np.diff(cmds[:, 1]) / dt
        straight = straight_mask(path, result.states[1:-1])[:dw.size]
        if np.any(straight):
            jitter = float(np.sqrt(np.mean(dw[straight] ** 2)))
    if cmds.shape[0] >= 3:
        jerk = float(np.sqrt(np.mean((np.diff(cmds[:, 0], 2) / (dt * dt)) ** 2)))
    iterations = result.iterations[np.isfinite(result.iterations)]
    cost = float(np.mean(iterations)) * cfg.horizon if iterations.size else 0.0
    return RunFigures(cross_track_rms=m.cross_track_rms, cross_track_max=m.cross_track_max,
                      goal_position=m.final_distance_to_goal, goal_heading=heading,
                      time_to_goal=float(result.t[-1]), jitter=jitter, jerk=jerk, cost=cost,
                      reached=bool(result.goal_reached))

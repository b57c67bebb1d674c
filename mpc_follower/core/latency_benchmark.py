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
Nav2's Regulated Pure Pursuit latency benchmark, ported: its plants, paths, goal check and metric.

Upstream (ros-navigation/navigation2, main, not in Jazzy):
``nav2_regulated_pure_pursuit_controller/test/test_latency_benchmark.cpp`` at 0cf74067, with the
path builders of its ``test/path_utils/`` (a8ded846), Nav2's ``SimpleGoalChecker`` and
``nav2_util::distance_from_path``. Re-written here in Python (no code copied); what the
benchmark does:

* **Plant**, per axis (``PlantModel``, run by ``core.sim.UnicycleSim``): command -> deadband
  (cut to zero) -> gain -> clamp (|v| <= 1 m/s, |w| <= 2.5 rad/s) -> dead time -> first-order
  lag, with velocity noise on the motion while it moves; 5 plant steps per control period.
* **Paths** (``swath_path``, ``s_curve_path``): poses every 0.05 m. A 32 m swath (four 6 m rows
  joined by U-turns of radius 1, 1 and 0.6 m) that the robot starts 90 degrees off and whose
  goal is turned 90 degrees more (a final turn in place); a 14 m S-curve of quarter turns of
  radius 1.5 to 0.7 m.
* **Loop** (``run``): 20 Hz from t = 100 s. Each tick the path handler of Nav2's controller
  server gives the controller the plan from the pose closest to the robot (searched within 1 m
  of the last one) up to 4 m on (``LocalPlan``); Nav2's goal checker (0.25 m, 0.25 rad,
  stateful, on the local plan once it is under 1 m) ends the run; else the controller's
  command is sent. At most 4x the path's time at 0.5 m/s plus 20 s. Then the command is zero
  for 2 s of settling.
* **Metric** (``RunResult``): RMS of the cross-track error over every tick, the start and the
  2 s of settling included (the robot's pose at each tick before its command acts, and after
  each settling period); the largest; the overshoot of the first turn onto the path (while
  under 0.3 m travelled) and of the final turn onto the goal heading (within 0.25 m of the
  goal), and the reversals of the final turn's command.

What differs from upstream: the plant (``core.sim``) integrates the unicycle exactly over each
plant step with the twist at its end, where upstream moves with the mean of the twists at the
step's start and end and the heading half-way; ``run(..., upstream_plant=True)`` runs
``UpstreamPlant``, that integration, instead (a cross-check of what the difference costs). The
noise is numpy's generator, not ``std::mt19937``: its realisation differs, its statistics do not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.model import wrap_angle
from mpc_follower.core.sim import SimParams, SimState, UnicycleSim

FloatArray = NDArray[np.float64]

CONTROL_DT = 0.05            # s, the controller's period (20 Hz)
PLANT_SUBSTEPS = 5           # plant steps per control period
START_TIME = 100.0           # s, the clock at the first tick
LOCAL_PLAN_LENGTH = 4.0      # m of plan the controller gets each tick
PLAN_SEARCH_WINDOW = 1.0     # m of plan searched for the closest pose, from the last one
SETTLE_TIME = 2.0            # s of zero command after the run, sampled too
PATH_SPACING = 0.05          # m between the paths' poses
NOMINAL_SPEED = 0.5          # m/s, for the longest run allowed
PLANT_MAX_LINEAR_VEL = 1.0   # m/s, the plant's clamp
PLANT_MAX_ANGULAR_VEL = 2.5  # rad/s, the plant's clamp
MOVING = 1e-3                # m/s or rad/s: the plant's noise acts over it
SEED = 42                    # the plant noise's seed

# Nav2's SimpleGoalChecker defaults, which the benchmark keeps.
XY_GOAL_TOLERANCE = 0.25     # m
YAW_GOAL_TOLERANCE = 0.25    # rad
PATH_LENGTH_TOLERANCE = 1.0  # m of local plan under which the goal is checked

# The final turn's overshoot counts within this distance of the goal (m); the first turn's
# while the robot has travelled less than START_TRAVEL (m).
GOAL_OVERSHOOT_RADIUS = 0.25
START_TRAVEL = 0.3
REVERSAL_MIN_W = 0.05        # rad/s: smaller final-turn commands do not count as reversals


def _wrap(angle: float) -> float:
    return float(wrap_angle(angle))


# --------------------------------------------------------------------------- paths

Segment = tuple[float, float]      # (length m, 0) for a straight, (radius m, angle rad) for an arc


def straight(length: float) -> Segment:
    """Return a straight segment of ``length`` m."""
    return (float(length), 0.0)


def arc(radius: float, radians: float) -> Segment:
    """Return an arc of ``radius`` m turning ``radians`` (left > 0)."""
    return (float(radius), float(radians))


def generate_path(segments: Sequence[Segment], start: ArrayLike = (0.0, 0.0, 0.0),
                  spacing: float = PATH_SPACING) -> FloatArray:
    """
    Build a path of poses (M, 3) [x, y, yaw] from ``start`` through ``segments``.

    As Nav2's ``path_utils``: a straight adds floor(length / spacing) poses ``spacing`` apart
    along the heading; an arc of radius r turning a adds n = floor(r |a| / spacing) poses, each
    the last one moved by the chord 2 r sin(|a| / 2n) along its heading and then turned a / n.
    """
    x, y, yaw = (float(v) for v in np.asarray(start, dtype=float).reshape(3))
    poses = [(x, y, yaw)]
    for size, radians in segments:
        if radians == 0.0:
            n = math.floor(size / spacing)
            step, chord = 0.0, spacing
        else:
            n = math.floor(size * abs(radians) / spacing)
            step = radians / n
            chord = 2.0 * size * math.sin(abs(step) / 2.0)
        for _ in range(n):
            x += chord * math.cos(yaw)
            y += chord * math.sin(yaw)
            yaw += step
            poses.append((x, y, yaw))
    out = np.array(poses)
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def swath_path() -> FloatArray:
    """Return the boustrophedon swath (32.2 m), its goal turned 90 degrees left."""
    half = math.pi
    path = generate_path([straight(6.0), arc(1.0, half), straight(6.0), arc(1.0, -half),
                          straight(6.0), arc(0.6, half), straight(6.0)])
    path[-1, 2] = wrap_angle(path[-1, 2] + math.pi / 2.0)
    return path


def s_curve_path() -> FloatArray:
    """Return the S-curve (14.3 m): quarter turns of radius 1.5 down to 0.7 m."""
    q = math.pi / 2.0
    return generate_path([straight(1.0), arc(1.5, q), arc(1.5, -q), arc(1.0, -q), arc(1.0, q),
                          arc(0.7, q), arc(0.7, -q), arc(0.7, -q), arc(0.7, q), straight(1.0)])


def path_length(poses: ArrayLike) -> float:
    """Return the length of a path of poses (m), the sum of its segments."""
    p = np.asarray(poses, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))))


@dataclass(frozen=True)
class BenchmarkScenario:
    """A path of the benchmark, the robot's start heading, and whether the goal needs a turn."""

    name: str
    plan: FloatArray          # (M, 3) poses; the start is the first one's position
    start_yaw: float          # rad
    rotate_at_goal: bool      # the goal heading differs from the path's: a final turn

    @property
    def goal(self) -> FloatArray:
        """Return the goal pose (3,): the plan's last."""
        return self.plan[-1]


def scenarios() -> tuple[BenchmarkScenario, ...]:
    """Return the benchmark's two scenarios: ``swath`` (start 90 deg off) and ``s_curve``."""
    return (BenchmarkScenario('swath', swath_path(), math.pi / 2.0, True),
            BenchmarkScenario('s_curve', s_curve_path(), 0.0, False))


# --------------------------------------------------------------------------- plants

@dataclass(frozen=True)
class PlantModel:
    """A drive train of the benchmark, per axis; ``sim_params`` makes it a ``core.sim`` plant."""

    name: str
    linear_delay: float = 0.0             # s
    angular_delay: float = 0.0            # s
    linear_time_constant: float = 0.0     # s
    angular_time_constant: float = 0.0    # s
    linear_gain: float = 1.0
    angular_gain: float = 1.0
    linear_deadband: float = 0.0          # m/s
    angular_deadband: float = 0.0         # rad/s
    linear_noise: float = 0.0             # m/s, std on the motion while moving
    angular_noise: float = 0.0            # rad/s, likewise

    @property
    def is_identity(self) -> bool:
        """Whether the plant does exactly and at once what it is told (below its clamp)."""
        return (self.linear_delay == self.angular_delay == 0.0
                and self.linear_time_constant == self.angular_time_constant == 0.0
                and self.linear_gain == self.angular_gain == 1.0
                and self.linear_deadband == self.angular_deadband == 0.0)

    def sim_params(self, seed: int = SEED) -> SimParams:
        """Return the ``core.sim`` parameters of this plant (clamp 1 m/s, 2.5 rad/s)."""
        return SimParams(max_linear_vel=PLANT_MAX_LINEAR_VEL,
                         max_angular_vel=PLANT_MAX_ANGULAR_VEL,
                         linear_delay=self.linear_delay, angular_delay=self.angular_delay,
                         linear_time_constant=self.linear_time_constant,
                         angular_time_constant=self.angular_time_constant,
                         linear_gain=self.linear_gain, angular_gain=self.angular_gain,
                         linear_deadband=self.linear_deadband,
                         angular_deadband=self.angular_deadband,
                         motion_noise_std=(self.linear_noise, self.angular_noise), seed=seed)


def plant(name: str, delay: float, tau: float, angular_gain: float = 1.0,
          linear_deadband: float = 0.0, angular_deadband: float = 0.0,
          linear_noise: float = 0.0, angular_noise: float = 0.0) -> PlantModel:
    """Return a plant with the same dead time and lag on both axes, as the benchmark builds."""
    return PlantModel(name, delay, delay, tau, tau, 1.0, angular_gain, linear_deadband,
                      angular_deadband, linear_noise, angular_noise)


#: The README's robot: "legged-like: large delay and lag, under-turning, deadbands and gait
#: sway": 0.3 s + 0.3 s on both axes, angular gain 0.8, deadbands 0.05 m/s and 0.1 rad/s,
#: motion noise 0.03 m/s and 0.05 rad/s.
LEGGED = plant('legged', 0.3, 0.3, 0.8, 0.05, 0.1, 0.03, 0.05)


def plants(full: bool = False) -> tuple[PlantModel, ...]:
    """
    Return the benchmark's plants: its CI subset, or with ``full`` its grid, then ``LEGGED``.

    The subset: ideal, 0.25 s + 0.2 s, 0.4 s + 0.4 s (the final-turn overshoot case). The grid:
    every dead time of 0, 0.1, 0.25, 0.4 s with every lag of 0, 0.2, 0.4 s.
    """
    if full:
        grid = [plant(f'd{d:.2f}_tau{tau:.2f}', d, tau)
                for d in (0.0, 0.1, 0.25, 0.4) for tau in (0.0, 0.2, 0.4)]
    else:
        grid = [plant('d0.00_tau0.00', 0.0, 0.0), plant('d0.25_tau0.20', 0.25, 0.2),
                plant('d0.40_tau0.40', 0.4, 0.4)]
    return tuple(grid) + (LEGGED,)


class UpstreamPlant:
    """
    The benchmark's own plant integration, for a cross-check of ``core.sim``'s.

    The same stages (``SimParams.steady_state``, per-axis dead time, exact lag factor); the
    pose moves over each step with the mean of the lagged twist before and after it plus the
    noise, the heading taken half-way. The noise is drawn only while moving.
    """

    def __init__(self, params: SimParams) -> None:
        """Take the plant's parameters (``PlantModel.sim_params``)."""
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self.reset((0.0, 0.0, 0.0))

    def reset(self, pose: ArrayLike, t: float = 0.0) -> SimState:
        """Put the robot at rest at ``pose`` at time ``t``."""
        self._pose = [float(v) for v in np.asarray(pose, dtype=float).reshape(3)]
        self._t = float(t)
        self._lag = [0.0, 0.0]
        self._sent: list[tuple[float, float, float]] = []
        self.state = SimState(t=self._t, pose=self._pose, twist=(0.0, 0.0))
        return self.state

    def _in_effect(self, delay: float, axis: int) -> float:
        for sent in reversed(self._sent):
            if sent[0] + delay <= self._t + 1e-9:
                return sent[1 + axis]
        return 0.0

    def step(self, cmd: ArrayLike, dt: float) -> SimState:
        """Send ``cmd`` now and move the plant ``dt`` s on."""
        p = self.params
        u = [float(c) for c in np.asarray(cmd, dtype=float).reshape(2)]
        if not self._sent or self._sent[-1][0] != self._t:
            self._sent.append((self._t, u[0], u[1]))
        delays = p.delays
        target = p.steady_state((self._in_effect(float(delays[0]), 0),
                                 self._in_effect(float(delays[1]), 1)))
        new = [self._lag[i] + (1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0)
               * (float(target[i]) - self._lag[i])
               for i, tau in enumerate(float(t) for t in p.time_constants)]
        measured = list(new)
        if any(p.motion_noise_std) and (abs(new[0]) > MOVING or abs(new[1]) > MOVING):
            n = self._rng.normal(0.0, 1.0, 2)
            measured = [new[i] + p.motion_noise_std[i] * float(n[i]) for i in range(2)]
        v = 0.5 * (self._lag[0] + new[0]) + measured[0] - new[0]
        w = 0.5 * (self._lag[1] + new[1]) + measured[1] - new[1]
        x, y, yaw = self._pose
        mid = yaw + 0.5 * w * dt
        self._pose = [x + v * math.cos(mid) * dt, y + v * math.sin(mid) * dt,
                      _wrap(yaw + w * dt)]
        self._lag = new
        self._t += dt
        oldest = self._t - float(max(delays)) - 1.0
        while len(self._sent) > 2 and self._sent[1][0] < oldest:
            del self._sent[0]
        self.state = SimState(t=self._t, pose=self._pose, twist=measured)
        return self.state


# --------------------------------------------------------------------------- goal, path

class GoalChecker:
    """
    Nav2's ``SimpleGoalChecker`` at its defaults: position, then heading, stateful.

    The goal counts only once the local plan is no longer than ``path_length_tolerance``;
    the position once within ``xy_goal_tolerance`` is latched (stateful) until ``reset``.
    """

    def __init__(self, xy_goal_tolerance: float = XY_GOAL_TOLERANCE,
                 yaw_goal_tolerance: float = YAW_GOAL_TOLERANCE,
                 path_length_tolerance: float = PATH_LENGTH_TOLERANCE) -> None:
        """Set the tolerances (m, rad, m)."""
        self.xy_goal_tolerance = float(xy_goal_tolerance)
        self.yaw_goal_tolerance = float(yaw_goal_tolerance)
        self.path_length_tolerance = float(path_length_tolerance)
        self._check_xy = True

    def reset(self) -> None:
        """Forget the latched position."""
        self._check_xy = True

    def is_goal_xy_reached(self, pose: ArrayLike, goal: ArrayLike, local_plan: ArrayLike) -> bool:
        """Whether the position is reached (latched once it is)."""
        if path_length(local_plan) > self.path_length_tolerance:
            return False
        if self._check_xy:
            dx, dy = float(pose[0]) - float(goal[0]), float(pose[1]) - float(goal[1])
            if dx * dx + dy * dy > self.xy_goal_tolerance ** 2:
                return False
            self._check_xy = False
        return True

    def is_goal_reached(self, pose: ArrayLike, goal: ArrayLike, local_plan: ArrayLike) -> bool:
        """Whether the position is reached and the heading is within its tolerance."""
        if not self.is_goal_xy_reached(pose, goal, local_plan):
            return False
        return abs(_wrap(float(goal[2]) - float(pose[2]))) <= self.yaw_goal_tolerance


class PlanGeometry:
    """A plan's positions, segment lengths and distances along it, computed once."""

    def __init__(self, plan: ArrayLike) -> None:
        """Take a plan (M, 3) of poses, M >= 2."""
        self.plan = np.asarray(plan, dtype=float)
        self.xy = self.plan[:, :2]
        self.seg = np.diff(self.xy, axis=0)
        self.seg_len = np.hypot(self.seg[:, 0], self.seg[:, 1])
        self.along = np.concatenate(([0.0], np.cumsum(self.seg_len)))   # m at each pose

    def distance_from_path(self, point: ArrayLike, start: int, window: float
                           ) -> tuple[float, int]:
        """
        Return (signed distance to the plan, closest segment) as ``nav2_util``'s does.

        Segments from ``start`` on are searched while the plan travelled from ``start`` before
        them is no more than ``window`` m; the first nearest wins; left of the path is > 0.
        """
        p = np.asarray(point, dtype=float)[:2]
        last = len(self.seg)
        travelled = self.along[start:last] - self.along[start]
        idx = start + np.flatnonzero(travelled <= window)
        a = self.xy[idx]
        d = self.seg[idx]
        len2 = np.einsum('ij,ij->i', d, d)
        rel = p - a
        with np.errstate(invalid='ignore', divide='ignore'):
            frac = np.where(len2 > 1e-9, np.einsum('ij,ij->i', rel, d) / len2, 0.0)
        frac = np.clip(frac, 0.0, 1.0)
        dist = np.hypot(*(rel - frac[:, None] * d).T)
        k = int(np.argmin(dist))
        i = int(idx[k])
        cross = d[k, 0] * rel[k, 1] - d[k, 1] * rel[k, 0]
        return (float(dist[k]) if cross >= 0.0 else -float(dist[k])), i


class LocalPlan:
    """
    The local plan Nav2's controller server hands its controller each tick.

    From the pose closest to the robot, searched from the last tick's closest pose over the
    poses up to 1 m on along the plan (the last of equally close ones; never the plan's last
    pose, so that two remain), up to 4 m of plan.
    """

    def __init__(self, plan: ArrayLike, length: float = LOCAL_PLAN_LENGTH,
                 search: float = PLAN_SEARCH_WINDOW) -> None:
        """Take the global plan (M, 3)."""
        self.geometry = PlanGeometry(plan)
        self.length = float(length)
        self.search = float(search)
        self.start = 0

    def reset(self) -> None:
        """Start over from the plan's first pose."""
        self.start = 0

    def update(self, pose: ArrayLike) -> FloatArray:
        """Return the local plan (K, 3) for the robot at ``pose``, moving its start on."""
        g = self.geometry
        m = len(g.plan)
        s0 = self.start
        beyond = np.flatnonzero(g.along[s0 + 1:] - g.along[s0] > self.search)
        end = s0 + 1 + int(beyond[0]) if len(beyond) else m
        d = np.hypot(*(g.xy[s0:end] - np.asarray(pose, dtype=float)[:2]).T)
        closest = s0 + len(d) - 1 - int(np.argmin(d[::-1]))
        if closest == m - 1:
            closest -= 1
        self.start = closest
        stop = np.searchsorted(g.along - g.along[closest], self.length, side='right')
        return g.plan[closest:max(int(stop), closest + 1)]


# --------------------------------------------------------------------------- loop

@dataclass(frozen=True)
class Tick:
    """What a controller is given each tick (SI units; poses [x, y, yaw] in the plan's frame)."""

    t: float                  # s, when the pose was true and the command is sent
    pose: FloatArray          # (3,)
    twist: FloatArray         # (2,) measured (v, w)
    local_plan: FloatArray    # (K, 3)
    goal: FloatArray          # (3,)
    checker: GoalChecker


class BenchmarkController(Protocol):
    """A controller in the benchmark's loop."""

    name: str

    def reset(self, scenario: BenchmarkScenario) -> None:
        """Forget every state; the run on ``scenario`` starts."""

    def compute(self, tick: Tick) -> tuple[float, float]:
        """Return the command (v, w) for ``tick``."""


@dataclass(frozen=True)
class RunResult:
    """One run's figures (m, s, rad), as the benchmark prints them."""

    success: bool
    rms_cte: float
    max_cte: float
    time: float                     # s to the goal (or to the end of the allowed time)
    final_xy_error: float           # m from the goal after settling
    final_yaw_error: float          # rad from the goal heading after settling
    start_overshoot: float          # rad past the path heading in the first turn
    goal_overshoot: float           # rad past the goal heading in the final turn
    goal_rotation_reversals: int
    # Each sample: t, x, y, yaw, measured v, w, command v, w, signed cross-track error.
    trace: FloatArray = field(default_factory=lambda: np.empty((0, 9)), repr=False)


def max_steps(plan: ArrayLike) -> int:
    """Return the most ticks of a run: 4x the plan's time at 0.5 m/s, plus 20 s."""
    return int(4.0 * path_length(plan) / NOMINAL_SPEED / CONTROL_DT) + 400


def run(scenario: BenchmarkScenario, plant_model: PlantModel,
        controller: BenchmarkController, seed: int = SEED,
        upstream_plant: bool = False) -> RunResult:
    """
    Run ``controller`` on ``scenario`` over ``plant_model``; return its figures.

    The robot starts at rest on the plan's first position, heading ``scenario.start_yaw``.
    The plant is a ``core.sim.UnicycleSim``; with ``upstream_plant``, ``UpstreamPlant``.
    """
    plan = scenario.plan
    goal = scenario.goal
    geometry = PlanGeometry(plan)
    local = LocalPlan(plan)
    checker = GoalChecker()
    controller.reset(scenario)
    params = plant_model.sim_params(seed)
    sim = UpstreamPlant(params) if upstream_plant else UnicycleSim(params)
    sim.reset((plan[0, 0], plan[0, 1], scenario.start_yaw), t=START_TIME)
    path_start_yaw = float(plan[0, 2])
    start_sign = math.copysign(1.0, _wrap(path_start_yaw - scenario.start_yaw))
    h = CONTROL_DT / PLANT_SUBSTEPS

    closest = 0
    prev = np.array(plan[0, :2])
    travelled = 0.0
    squares: list[float] = []
    max_cte = 0.0
    start_os = goal_os = 0.0
    goal_sign = 0.0
    last_goal_w = 0.0
    reversals = 0
    rows: list[tuple[float, ...]] = []

    def sample(t: float, cmd: tuple[float, float]) -> None:
        nonlocal closest, prev, travelled, max_cte, start_os, goal_os, goal_sign
        nonlocal last_goal_w, reversals
        state = sim.state
        x, y, yaw = (float(v) for v in state.pose)
        cte, closest = geometry.distance_from_path((x, y), closest, PLAN_SEARCH_WINDOW)
        squares.append(cte * cte)
        max_cte = max(max_cte, abs(cte))
        travelled += math.hypot(x - prev[0], y - prev[1])
        prev = np.array((x, y))
        if travelled < START_TRAVEL:
            e = _wrap(path_start_yaw - yaw)
            start_os = max(start_os, -start_sign * e)
        if math.hypot(x - goal[0], y - goal[1]) < GOAL_OVERSHOOT_RADIUS:
            e = _wrap(goal[2] - yaw)
            if goal_sign == 0.0:
                goal_sign = math.copysign(1.0, e)
            goal_os = max(goal_os, -goal_sign * e)
            if abs(cmd[1]) > REVERSAL_MIN_W:
                if last_goal_w * cmd[1] < 0.0:
                    reversals += 1
                last_goal_w = cmd[1]
        rows.append((t, x, y, yaw, float(state.twist[0]), float(state.twist[1]),
                     cmd[0], cmd[1], cte))

    success = False
    k = 0
    for k in range(max_steps(plan)):
        t = START_TIME + k * CONTROL_DT
        state = sim.state
        pose = np.array(state.pose)
        local_plan = local.update(pose)
        if checker.is_goal_reached(pose, goal, local_plan):
            success = True
            break
        tick = Tick(t, pose, np.array(state.twist), local_plan, goal, checker)
        cmd = tuple(float(c) for c in controller.compute(tick))
        sample(t, cmd)
        for _ in range(PLANT_SUBSTEPS):
            sim.step(cmd, h)
    else:
        k += 1
    t_end = START_TIME + k * CONTROL_DT
    for s in range(int(SETTLE_TIME / CONTROL_DT)):
        for _ in range(PLANT_SUBSTEPS):
            sim.step((0.0, 0.0), h)
        sample(t_end + (s + 1) * CONTROL_DT, (0.0, 0.0))

    final = sim.state.pose
    return RunResult(
        success=success,
        rms_cte=math.sqrt(sum(squares) / len(squares)) if squares else 0.0,
        max_cte=max_cte, time=k * CONTROL_DT,
        final_xy_error=math.hypot(final[0] - goal[0], final[1] - goal[1]),
        final_yaw_error=abs(_wrap(goal[2] - final[2])),
        start_overshoot=start_os, goal_overshoot=goal_os, goal_rotation_reversals=reversals,
        trace=np.array(rows).reshape(-1, 9))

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

"""The path follower: progress along the path, the reference window, the MPC and its guards."""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.collision import BLOCKED_SPEED
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.drivetrain import InFlight, predict
from mpc_follower.core.model import exact_step, wrap_angle
from mpc_follower.core.mpc import input_bounds, LinearMpc, MpcProblem, MpcSolver
from mpc_follower.core.reference import MAX_COORDINATE, PathReference, Projection

FloatArray = NDArray[np.float64]

# The follower's own last answer counts as standing still below this |v| (m/s) and below
# this share of max_angular_vel in |w| (turning in place is not a stall).
_STOPPED = 1e-3
_STILL_TURN = 0.05
# The window start leads a standing robot by at most this much (m).
_MAX_LEAD = 0.1
# Turning to the goal heading plans with this share of max_angular_accel: at half of it the
# profile w = sqrt(2 a |e|) sampled at dt never asks for more than the bound's step.
_TURN_ACCEL = 0.5
# Within this of pi from the goal heading, the robot keeps turning the way it turns (either
# way is as short; a heading error that wraps round must not reverse the turn).
_KEEP_TURNING = math.pi - 0.05


def _empty() -> FloatArray:
    return np.zeros((0, 3))


def _no_twist() -> FloatArray:
    return np.zeros((0, 2))


def _time(value: float | None) -> float | None:
    """Return ``value`` as a finite float, or None (None, not a number, not finite)."""
    try:
        t = float(value)                                  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return t if math.isfinite(t) else None


def _distance(px: float, py: float, point: FloatArray) -> float:
    """Return the distance from (px, py) to a path point (m)."""
    return math.hypot(px - float(point[0]), py - float(point[1]))


class Status(str, enum.Enum):
    """What the follower did this tick."""

    OK = 'ok'
    NO_PATH = 'no_path'
    INVALID_POSE = 'invalid_pose'
    GOAL_REACHED = 'goal_reached'
    FALLBACK = 'fallback'
    SOLVER_FAILED = 'solver_failed'
    ROTATING_TO_GOAL = 'rotating_to_goal'    # at the goal position, turning to its heading
    BLOCKED = 'blocked'                      # the speed limit is ~0: stopped

    @staticmethod
    def is_stop(status: 'Status') -> bool:
        """Whether the status commands v = w = 0."""
        return status in _STOPS

    def __str__(self) -> str:
        return self.value


_STOPS = frozenset({Status.NO_PATH, Status.INVALID_POSE, Status.GOAL_REACHED,
                    Status.SOLVER_FAILED, Status.BLOCKED})


@dataclass(frozen=True)
class Command:
    """One tick's result: the command to apply and what the controller saw and planned."""

    v: float
    w: float
    status: Status
    predicted: FloatArray = field(default_factory=_empty)  # (N+1, 3) plan; empty when stopped
    reference: FloatArray = field(default_factory=_empty)  # (N+1, 3) reference; empty too
    solve_time: float = 0.0                 # seconds for the whole tick
    cross_track_error: float = float('nan')  # signed, positive left of the path (m)
    progress: float = 0.0                   # arc length of the nearest point (m)
    path_length: float = 0.0                # m
    iterations: int = 0
    # With a drive-train lag (cfg.lag_states): the actual (v, w) predicted beside
    # ``predicted``, (N+1, 2); empty otherwise. With a dead time or an odometry stamp before
    # the tick, ``predicted[0]`` is the pose when this command takes effect, and
    # ``in_flight`` (K, 3) the poses the robot is predicted to pass on its way there (the
    # commands in flight), the last one ``predicted[0]``; empty otherwise.
    predicted_twist: FloatArray = field(default_factory=_no_twist)
    in_flight: FloatArray = field(default_factory=_empty)

    @property
    def u(self) -> FloatArray:
        """Return the command as an array [v, w]."""
        return np.array([self.v, self.w])


class PathFollower:
    """
    Follow a path with the linearized MPC; one ``compute`` call per control tick.

    ``solver`` replaces the OSQP MPC by any object with ``solve(MpcProblem) -> MpcSolution``
    and ``reset()``; it is rebuilt as ``type(solver)(cfg)`` when the configuration changes.
    """

    def __init__(self, cfg: MpcConfig | None = None, solver: MpcSolver | None = None) -> None:
        """Follow with ``cfg`` (default: ``MpcConfig()``) and ``solver`` (default: LinearMpc)."""
        self._cfg = cfg if cfg is not None else MpcConfig()
        self._derive()
        self._solver = solver if solver is not None else LinearMpc(self._cfg)
        self._ref: PathReference | None = None
        self._goal_yaw: float | None = None
        self._u_prev = np.zeros(2)
        self._reset_progress()
        self._reset_drive_train()

    def _reset_drive_train(self) -> None:
        """Forget the commands in flight, the actual twist's estimate and the own clock."""
        self._in_flight = InFlight()
        self._clock = 0.0               # the tick's time when ``compute`` is given no ``now``
        self._now = 0.0                 # this tick's time (s)
        self._twist_estimate: tuple[float, FloatArray] | None = None   # (time, actual twist)

    def _derive(self) -> None:
        """Precompute what each tick needs from the configuration."""
        cfg = self._cfg
        dv, dw = cfg.input_steps
        self._limits = (dv, dw, cfg.v_lower, cfg.max_linear_vel, cfg.max_angular_vel,
                        cfg.wheel_separation / 2.0, cfg.max_wheel_speed)
        # The robot moves at most max_linear_vel * dt a tick: the progress search looks ten
        # ticks of that ahead, at least 1 m, and never the horizon (a long one would reach
        # the far side of a crossing).
        self._ahead = max(1.0, 10.0 * cfg.max_linear_vel * cfg.dt)
        # The window start's least advance a tick and its most lead on the robot (m).
        self._creep = cfg.min_approach_linear_velocity * cfg.dt
        self._lead = min(cfg.horizon * self._creep, _MAX_LEAD)
        self._still_w = _STILL_TURN * cfg.max_angular_vel
        self._turn_top = cfg.max_angular_vel
        if cfg.max_wheel_speed > 0.0:
            self._turn_top = min(self._turn_top,
                                 cfg.max_wheel_speed / (0.5 * cfg.wheel_separation))

    @property
    def config(self) -> MpcConfig:
        """Return the configuration in force."""
        return self._cfg

    @property
    def reference_path(self) -> PathReference | None:
        """Return the preprocessed path, or None."""
        return self._ref

    @property
    def goal_reached(self) -> bool:
        """Whether the current path's goal has been reached."""
        return self._goal

    @property
    def goal_yaw(self) -> float | None:
        """Return the current path's goal heading (rad, wrapped), or None: none."""
        return self._goal_yaw

    @property
    def predicted(self) -> FloatArray:
        """Return the last tick's predicted poses (N+1, 3), the first the robot's; empty: stop."""
        return self._predicted

    def _reset_progress(self) -> None:
        self._s: float | None = None
        self._section = 0
        self._goal = False
        self._near_goal = 0
        self._fallbacks = 0
        self._plan: FloatArray | None = None
        # The reference's own speed at the robot (m/s): each window may speed up from it at
        # most at the planning acceleration. None: start from the last command's |v|.
        self._ref_speed: float | None = None
        # Where the last window started, and the robot's progress then (m along the path).
        self._s_ref: float | None = None
        self._s_robot = 0.0
        self._answer = (0.0, 0.0)     # the follower's own last command (v, w)
        # With a goal heading: the goal position is reached (latched), and the ticks within
        # yaw_goal_tolerance of the heading since.
        self._at_goal = False
        self._near_heading = 0
        self._predicted = _empty()

    def set_path(self, path: ArrayLike, goal_yaw: float | None = None) -> None:
        """
        Follow a new path, (M, 2) [x, y] or (M, 3) [x, y, yaw]; progress starts over.

        ``goal_yaw`` (rad): the goal heading. When given, the robot turns in place to it at the
        goal position (status ``rotating_to_goal``) before the goal counts as reached; None
        (the default): no goal heading, the goal is the position alone. The caller decides:
        an (M, 3) path's last yaw may be a tangent (a node takes a message's last orientation
        unless every pose has the identity orientation).

        Raises ``ValueError`` for a non-finite path or goal_yaw, a wrong shape, or fewer than
        two distinct points; the previous path is then kept.
        """
        if goal_yaw is not None:
            try:
                goal_yaw = float(goal_yaw)
            except (TypeError, ValueError):
                raise ValueError(f'goal_yaw: must be a number, got {goal_yaw!r}') from None
            if not math.isfinite(goal_yaw):
                raise ValueError(f'goal_yaw: must be finite, got {goal_yaw!r}')
            goal_yaw = float(wrap_angle(goal_yaw))
        ref = PathReference(path, self._cfg)
        self._ref = ref
        self._goal_yaw = goal_yaw
        self._reset_progress()
        self._solver.reset()

    def clear_path(self) -> None:
        """Forget the path: ``compute`` stops until a new one is set."""
        self._ref = None
        self._goal_yaw = None
        self._reset_progress()
        self._solver.reset()

    def reset(self) -> None:
        """Forget progress, the last command, the commands in flight and the warm start."""
        self._reset_progress()
        self._u_prev = np.zeros(2)
        self._reset_drive_train()
        self._solver.reset()

    def commanded(self, t: float, v: float, w: float) -> None:
        """
        Record that (v, w) was sent to the robot at ``t`` (s, the clock of ``compute``'s ``now``).

        Every command sent is in flight for ``input_delay`` s, and the prediction of the
        robot's state runs through them. ``compute`` records its own answer at its ``now``;
        a caller that sends something else (a zero for stale odometry, a blocked way) says
        so here; a command at the same ``t`` replaces the one recorded. Raises
        ``ValueError`` for a non-finite time or command.
        """
        t, v, w = float(t), float(v), float(w)
        if not (math.isfinite(t) and math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f'commanded: time and command must be finite, got {(t, v, w)}')
        self._in_flight.add(t, v, w)

    def update_config(self, cfg: MpcConfig) -> None:
        """Apply a new configuration; the path and the progress along it are kept."""
        if cfg == self._cfg:
            return
        ref = PathReference(self._ref.raw, cfg) if self._ref is not None else None
        solver = type(self._solver)(cfg)
        self._cfg, self._ref, self._solver = cfg, ref, solver
        self._derive()
        self._s_ref = None                             # the lead's bound may have changed
        self._plan = None
        self._fallbacks = 0
        if ref is not None and self._s is not None:
            # allow_reversing changes where the cusps, and so the sections, are.
            self._section = ref.section_of(self._s)

    def compute(self, pose: ArrayLike, last_command: ArrayLike | None = None, *,
                speed_limit: float | None = None, twist: ArrayLike | None = None,
                stamp: float | None = None, now: float | None = None) -> Command:
        """
        Return the command for the robot at ``pose``; never raises on a pose.

        Parameters
        ----------
        pose : array_like, shape (3,)
            (x, y, yaw) in m, m, rad; any yaw (it is wrapped to [-pi, pi)).
        last_command : array_like, shape (2,), optional
            (v, w) in m/s, rad/s: what the robot was last told, when that is not this
            follower's previous answer (a node that published zero while odometry was stale):
            the acceleration bounds start from it. By default they start from the previous
            answer.
        speed_limit : float, optional
            A bound on |v| for this tick (m/s; the obstacle check's allowed speed; inf or
            None: none). It bounds v at every step of the horizon and caps the window's
            reference speed; the acceleration bound still applies, except that a limit below
            what braking at max_linear_accel can reach from the last command wins (emergency
            braking: the obstacle check's limit normally leaves room to brake). Below 1e-3
            m/s (or NaN): a stop, status ``blocked``.
        twist : array_like, shape (2,), optional
            The measured actual (v, w) at ``stamp`` (m/s, rad/s; odometry's twist): the
            start of the lag states where an entry is finite; elsewhere (and without it) the
            follower predicts it from the commands sent. Unused without a lag.
        stamp : float, optional
            When ``pose`` (and ``twist``) was true (s); default ``now``.
        now : float, optional
            This tick's time (s), when the answer is sent; by default the follower's own
            clock, which starts at 0 and advances ``dt`` a call. With a dead time, or a
            ``stamp`` before ``now``, the robot's state is predicted from ``stamp`` to
            ``now + input_delay`` through the commands in flight (``commanded``), and the
            plan starts there.

        Returns
        -------
        Command
            The command (m/s, rad/s) and what the controller saw and planned; a zero command
            with a stop status for an invalid pose, no path, the goal, a failed solver or a
            blocked way (``speed_limit`` ~0); ``rotating_to_goal`` while turning in place to
            the goal heading (``set_path(goal_yaw=...)``).

        """
        start = time.perf_counter()
        t_now = self._clock if now is None else _time(now)
        self._now = t_now = self._clock if t_now is None else t_now
        self._clock = t_now + self._cfg.dt
        if last_command is not None:
            lc = np.asarray(last_command, dtype=float).reshape(-1)
            if lc.shape == (2,) and np.all(np.isfinite(lc)):
                told = abs(float(lc[0]))
                if self._ref_speed is not None and told < abs(float(self._u_prev[0])) - 1e-9:
                    # Someone else slowed the robot (a node's stop): the reference restarts
                    # from there. The follower's own answer, passed back, changes nothing.
                    self._ref_speed = min(self._ref_speed, told)
                lo, hi = input_bounds(self._cfg)
                self._u_prev = np.minimum(np.maximum(lc, lo), hi)
        try:
            if type(pose) is np.ndarray and pose.shape == (3,):
                px, py, pyaw = (float(c) for c in pose.tolist())
            else:
                px, py, pyaw = (float(c) for c in np.asarray(pose, dtype=float).reshape(3))
        except (TypeError, ValueError):
            return self._stop(Status.INVALID_POSE, start)
        if not (abs(px) <= MAX_COORDINATE and abs(py) <= MAX_COORDINATE and
                math.isfinite(pyaw)):                          # NaN fails every comparison
            return self._stop(Status.INVALID_POSE, start)
        ref = self._ref
        if ref is None:
            return self._stop(Status.NO_PATH, start)
        yaw = wrap_angle(pyaw)
        cfg = self._cfg
        t_pose = t_now if stamp is None else _time(stamp)
        t_pose = t_now if t_pose is None else t_pose
        in_flight = _empty()
        if cfg.input_delay > 0.0 or cfg.lag_states or t_pose != t_now:
            x0, in_flight = self._predict(np.array([px, py, yaw]), twist, t_pose, t_now)
            px, py = float(x0[0]), float(x0[1])
            x0[2] = yaw = wrap_angle(float(x0[2]))
        else:
            x0 = np.array([px, py, yaw])
        proj = self._advance(ref, px, py)
        if self._goal:
            return self._stop(Status.GOAL_REACHED, start, proj, ref)
        limit = self._speed_bound(speed_limit)
        if limit is not None and limit < BLOCKED_SPEED:
            self._plan = None
            return self._stop(Status.BLOCKED, start, proj, ref)
        if self._at_goal:
            return self._turn_to_goal(x0, start, proj, ref)
        if limit is not None and abs(float(self._u_prev[0])) > limit + self._limits[0]:
            # Emergency braking: the limit wins over the acceleration bound (the QP and the
            # guard start from the last command brought within one step of the limit).
            self._u_prev[0] = math.copysign(limit + self._limits[0], float(self._u_prev[0]))

        # The window speeds up from the reference's own speed, not the robot's: a robot that
        # lags (turning in place at a corner) must not hold its reference back, or the two
        # can wait for each other for good.
        speed = abs(float(self._u_prev[0])) if self._ref_speed is None else self._ref_speed
        s_ref = self._window_start(ref, proj.s)
        win = ref.window(s_ref, cfg.horizon, cfg.dt, yaw, speed=speed,
                         segment=proj.segment if s_ref == proj.s else None, limit=limit)
        self._ref_speed = abs(float(win.u_ref[0, 0]))
        sol = self._solver.solve(MpcProblem(x0=x0, x_ref=win.x_ref, u_ref=win.u_ref,
                                            u_prev=self._u_prev.copy(), v_limit=limit))
        # One sum is finite exactly when every entry is (NaN and inf propagate).
        if sol.ok and math.isfinite(float(sol.u.sum())):
            self._plan, self._fallbacks = sol.u, 0
            u, status, predicted = sol.u[0], Status.OK, sol.x
        elif self._plan is not None and self._fallbacks < min(cfg.max_fallback_steps,
                                                              len(self._plan) - 1):
            self._fallbacks += 1
            u, status, predicted = self._plan[self._fallbacks], Status.FALLBACK, sol.x
        else:
            self._plan = None
            return self._stop(Status.SOLVER_FAILED, start, proj, ref)
        v, w = self._guard(u)
        if limit is not None:
            v = min(max(v, -limit), limit)
        self._u_prev = np.array([v, w])
        self._answer = (v, w)
        self._in_flight.add(t_now, v, w)
        twist_plan = _no_twist()
        if cfg.lag_states:
            predicted, twist_plan = predicted[:, :3], predicted[:, 3:]
        self._predicted = predicted
        return Command(v=v, w=w, status=status, predicted=predicted, reference=win.x_ref,
                       solve_time=time.perf_counter() - start,
                       cross_track_error=proj.cross_track, progress=proj.s,
                       path_length=ref.length, iterations=sol.iterations,
                       predicted_twist=twist_plan, in_flight=in_flight)

    def _predict(self, pose: FloatArray, twist: ArrayLike | None, t_pose: float,
                 t_now: float) -> tuple[FloatArray, FloatArray]:
        """
        Return the state when this tick's command takes effect, and the poses on the way.

        The robot's pose (and, with a lag, its actual twist) at ``t_pose`` is driven through
        the commands in flight to ``t_now + input_delay``: a (3,) pose, or with lag states
        (5,) [pose, actual v, w]; the poses at the end of each integration step (K, 3).
        """
        cfg = self._cfg
        delay, taus = cfg.input_delay, cfg.time_constants
        flight = self._in_flight
        estimate = self._twist_estimate
        flight.prune(t_pose if estimate is None else min(t_pose, estimate[0]), delay)
        actual = self._actual_twist(twist, t_pose) if cfg.lag_states else np.zeros(2)
        segments = flight.segments(t_pose, t_now + delay, delay)
        if not segments:                        # the pose is of now and no dead time: as is
            x, actual_end, poses = pose, actual, _empty()
        else:
            x, actual_end, poses = predict(pose, actual, segments, taus, cfg.dt)
            if not all(map(math.isfinite, x.tolist() + actual_end.tolist())):   # np.all: 8 us
                x, actual_end, poses = pose, actual, _empty()
        if not cfg.lag_states:
            return x, poses
        return np.concatenate([x, actual_end]), poses

    def _actual_twist(self, twist: ArrayLike | None, t_pose: float) -> FloatArray:
        """
        Return the actual (v, w) at ``t_pose``: measured where finite, else predicted.

        The prediction runs the lag from the last estimate through the commands sent (no
        estimate yet: the command in effect then, zero if none); the result is the next
        estimate.
        """
        measured = np.full(2, np.nan)
        if twist is not None:
            try:
                measured = np.asarray(twist, dtype=float).reshape(2)
            except (TypeError, ValueError):
                pass
        mv, mw = measured.tolist()
        if math.isfinite(mv) and math.isfinite(mw):
            # Measured in full: no prediction needed (the usual tick with odometry's twist).
            actual = np.array([mv, mw])
            self._twist_estimate = (t_pose, actual)
            return actual
        cfg = self._cfg
        delay, taus = cfg.input_delay, cfg.time_constants
        estimate = self._twist_estimate
        if estimate is None:
            guess = np.array(self._in_flight.effective(t_pose, delay), dtype=float)
        elif estimate[0] < t_pose:
            segments = self._in_flight.segments(estimate[0], t_pose, delay)
            guess = predict(np.zeros(3), estimate[1], segments, taus, cfg.dt)[1]
        else:
            guess = estimate[1]
        actual = np.where(np.isfinite(measured), measured, guess)
        self._twist_estimate = (t_pose, actual)
        return actual

    def _speed_bound(self, speed_limit: float | None) -> float | None:
        """Return this tick's bound on |v| (m/s), or None when ``speed_limit`` binds nothing."""
        if speed_limit is None:
            return None
        limit = float(speed_limit)
        if math.isnan(limit):
            return 0.0                                  # unknown: the safe side
        cfg = self._cfg
        if limit >= max(cfg.max_linear_vel, abs(cfg.v_lower)):
            return None
        return max(limit, 0.0)

    def reference_ahead(self, distance: float) -> FloatArray:
        """
        Return the path's poses (K, 3) from the robot's progress to ``distance`` m further on.

        The first pose is at the progress, the last at ``distance`` m of arc length further
        (or the path's end), the resampled points between them; yaw is the heading the robot
        drives with (wrapped). For the obstacle check beyond the horizon; (0, 3) with no path.
        """
        ref = self._ref
        distance = float(distance)
        if ref is None or not distance >= 0.0:
            return _empty()
        s0 = min(self._s if self._s is not None else 0.0, ref.length)
        s1 = min(s0 + distance, ref.length)
        i0 = max(int(np.searchsorted(ref.s, s0, 'right')) - 1, 0)
        i1 = min(int(np.searchsorted(ref.s, s1, 'left')) + 1, len(ref.s))
        s_local = ref.s[i0:i1]
        s = np.concatenate(([s0], s_local[(s_local > s0) & (s_local < s1)], [s1]))
        poses = np.column_stack([np.interp(s, s_local, ref.points[i0:i1, 0]),
                                 np.interp(s, s_local, ref.points[i0:i1, 1]),
                                 np.interp(s, s_local, ref.heading[i0:i1])])
        wrap_angle(poses[:, 2], out=poses[:, 2])
        return poses

    def _turn_to_goal(self, x0: FloatArray, start: float, proj: Projection,
                      ref: PathReference) -> Command:
        """
        At the goal position: turn in place to the goal heading, then report the goal.

        v brakes to zero within the acceleration bound; w follows the profile
        sign(e) * min(w_max, sqrt(2 a |e|), |e| / dt) of the heading error e (the shortest
        way; a = half of max_angular_accel, so that it stops at the heading), limited by
        max_angular_accel against the last command. The goal is reached once |e| is within
        yaw_goal_tolerance and a zero command is within the acceleration bounds, and either
        |e| is within a quarter of it or two seconds have passed within it.
        """
        cfg = self._cfg
        dv, dw = self._limits[:2]
        pv, pw = (float(c) for c in self._u_prev.tolist())
        yaw = float(x0[2])
        e = self._heading_error(yaw, pw)
        tol = cfg.yaw_goal_tolerance
        if abs(e) <= tol and abs(pv) <= dv + 1e-9 and abs(pw) <= dw + 1e-9:
            self._near_heading += 1
            if abs(e) <= 0.25 * tol or self._near_heading >= 2.0 * cfg.controller_frequency:
                self._goal = True
                return self._stop(Status.GOAL_REACHED, start, proj, ref)
        v, w = self._turn_step(e, pv, pw)
        predicted = np.empty((cfg.horizon + 1, 3))
        predicted[0] = x0[:3]
        vk, wk = v, w
        for k in range(cfg.horizon):
            predicted[k + 1] = exact_step(predicted[k], (vk, wk), cfg.dt)
            vk, wk = self._turn_step(e - (float(predicted[k + 1, 2]) - yaw), vk, wk)
        goal = ref.points[-1]
        reference = np.tile([float(goal[0]), float(goal[1]), yaw + e], (cfg.horizon + 1, 1))
        self._u_prev = np.array([v, w])
        self._answer = (v, w)
        self._in_flight.add(self._now, v, w)
        self._predicted = predicted
        return Command(v=v, w=w, status=Status.ROTATING_TO_GOAL, predicted=predicted,
                       reference=reference, solve_time=time.perf_counter() - start,
                       cross_track_error=proj.cross_track, progress=proj.s,
                       path_length=ref.length)

    def _heading_error(self, yaw: float, pw: float) -> float:
        """Return the goal heading less ``yaw`` (rad), the shortest way unless turning past pi."""
        e = float(wrap_angle(self._goal_yaw - yaw))
        if abs(e) > _KEEP_TURNING and e * pw < 0.0:
            e += math.copysign(2.0 * math.pi, pw)
        return e

    def _turn_step(self, e: float, pv: float, pw: float) -> tuple[float, float]:
        """Return the next (v, w) turning in place by ``e`` (rad) from the command (pv, pw)."""
        cfg = self._cfg
        dv, dw, _, _, w_max, half_b, wheel_max = self._limits
        v = min(max(0.0, pv - dv), pv + dv)
        mag = min(self._turn_top, math.sqrt(2.0 * _TURN_ACCEL * cfg.max_angular_accel * abs(e)),
                  abs(e) / cfg.dt)
        w = min(max(math.copysign(mag, e), pw - dw), pw + dw)
        w = min(max(w, -w_max), w_max)
        if wheel_max > 0.0 and abs(v) + abs(w) * half_b > wheel_max:
            w = math.copysign(max(wheel_max - abs(v), 0.0) / half_b, w)
        return v, w

    def _window_start(self, ref: PathReference, s_robot: float) -> float:
        """
        Return where this tick's window starts: at the robot's progress, or a little ahead.

        A window anchored at the robot's nearest point alone has a fixed point: a robot told
        to stop (halfway round a tight corner with a low max_angular_vel) gets the same
        window every tick, and staying put can be that window's optimum, for good. So while
        the follower's own last answer is to stand still (|v| <= 1e-3 m/s and |w| at most 5 %
        of max_angular_vel: turning in place does not count), the start gains
        min_approach_linear_velocity * dt a tick on the robot, up to
        horizon * dt * min_approach_linear_velocity or 0.1 m and never past the section; the
        robot's forward progress takes that lead back. A robot that never stands still
        mid-path never sees the difference.
        """
        lead = 0.0
        if self._s_ref is not None and self._creep > 0.0:
            lead = self._s_ref - self._s_robot
            v, w = self._answer
            if abs(v) <= _STOPPED and abs(w) <= self._still_w:
                lead = min(lead + self._creep, self._lead)
            else:
                lead = max(0.0, lead - max(0.0, s_robot - self._s_robot))
        section_end = float(ref.sections[self._section + 1])
        start = min(s_robot + lead, max(section_end, s_robot))
        self._s_ref, self._s_robot = start, s_robot
        return start

    def _advance(self, ref: PathReference, px: float, py: float) -> Projection:
        """Project the robot at (px, py) (m) on the path; move progress and sections on."""
        cfg = self._cfg
        if self._s is None:
            proj = ref.project_start((px, py))
        else:
            proj = ref.project_xy(px, py, self._s, self._section, self._ahead)
        last = len(ref.sections) - 2
        section_end = ref.sections[self._section + 1]
        at_end = proj.s >= section_end - 1e-6 or (
            proj.s >= section_end - cfg.xy_goal_tolerance and
            _distance(px, py, ref.points[np.searchsorted(ref.s, section_end)]) <=
            cfg.xy_goal_tolerance)
        if at_end and self._section < last:
            self._section += 1
            self._s_ref = None                         # no lead carried past a cusp
            self._solver.reset()
            self._plan = None
            proj = ref.project_xy(px, py, section_end, self._section, 1.0)
        self._s = proj.s
        if self._section == last and proj.s >= ref.length - cfg.xy_goal_tolerance:
            # Within tolerance of the end, and either close to it or level with it (so the
            # robot does not stop at the rim of the tolerance circle while it can do better),
            # and slow enough to stop within the acceleration bounds (the MPC brings it to
            # rest at the end; after two seconds in the tolerance the goal counts anyway).
            to_goal = _distance(px, py, ref.points[-1])
            if to_goal <= cfg.xy_goal_tolerance and (
                    to_goal <= 0.25 * cfg.xy_goal_tolerance or proj.s >= ref.length - 1e-6):
                self._near_goal += 1
                step = np.array(cfg.input_steps)
                if np.all(np.abs(self._u_prev) <= step + 1e-9) or \
                        self._near_goal >= 2.0 * cfg.controller_frequency:
                    # With a goal heading, the position is reached: it stays so (latched)
                    # while the robot turns to the heading.
                    if self._goal_yaw is None:
                        self._goal = True
                    else:
                        self._at_goal = True
        return proj

    def _guard(self, u: FloatArray) -> tuple[float, float]:
        """Last line of defence: a finite command within every bound, whatever the solver said."""
        dv, dw, v_lo, v_hi, w_max, half_b, wheel_max = self._limits
        pv, pw = self._u_prev.tolist()
        v, w = u.tolist()                                # Python numbers: cheap to compare
        v, w = float(v), float(w)
        v = min(max(v if math.isfinite(v) else 0.0, pv - dv), pv + dv)
        w = min(max(w if math.isfinite(w) else 0.0, pw - dw), pw + dw)
        v = min(max(v, v_lo), v_hi)
        w = min(max(w, -w_max), w_max)
        if wheel_max > 0.0:
            need = abs(v) + abs(w) * half_b
            if need > wheel_max:
                scale = wheel_max / need
                v, w = v * scale, w * scale
        return v, w

    def _stop(self, status: Status, start: float, proj: Projection | None = None,
              ref: PathReference | None = None) -> Command:
        """Return a zero command with ``status``; ``start``: the tick's perf_counter (s)."""
        self._u_prev = np.zeros(2)
        self._answer = (0.0, 0.0)
        self._ref_speed = 0.0
        self._predicted = _empty()
        self._in_flight.add(self._now, 0.0, 0.0)
        if status in (Status.SOLVER_FAILED, Status.GOAL_REACHED):
            self._solver.reset()
        return Command(
            v=0.0, w=0.0, status=status, solve_time=time.perf_counter() - start,
            cross_track_error=proj.cross_track if proj is not None else float('nan'),
            progress=proj.s if proj is not None else 0.0,
            path_length=ref.length if ref is not None else 0.0)

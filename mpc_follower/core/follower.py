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
The path follower: progress along the path, the reference window, the MPC and its guards.

One tick (``PathFollower.compute``) reads as: the inputs (``_observe``: the clock, the last
command, the state predicted to when the command takes effect, the progress along the path),
the phase (``phases.PhaseMachine``), the phase's step (``_track``: the MPC; ``_turn_to_goal``;
``_stop``) and its command.

Why it stays whole (over 500 lines, a third of them docstrings): what is left is the state one
path's ticks share, the progress, the section, the window's lead, the reference's speed and
the last command, and the steps that read and write it; the phases' decision
(``phases``) and the state's prediction (``prediction``) are modules of their own.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.collision import BLOCKED_SPEED
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.model import wrap_angle
from mpc_follower.core.mpc import input_bounds, LinearMpc, MpcProblem, MpcSolver
from mpc_follower.core.phases import Decision, heading_error, Phase, PhaseMachine
from mpc_follower.core.phases import re_approach, rotate_to_goal, Situation, Status
from mpc_follower.core.phases import turn_limits
from mpc_follower.core.prediction import StatePredictor
from mpc_follower.core.reference import MAX_COORDINATE, PathReference, Projection

FloatArray = NDArray[np.float64]

# The follower's own last answer counts as standing still below this |v| (m/s) and below
# this share of max_angular_vel in |w| (turning in place is not a stall).
_STOPPED = 1e-3
_STILL_TURN = 0.05
# The re-approach stops within this share of xy_goal_tolerance of the goal (inside the quarter
# where the goal position counts as reached wherever the robot is level with the path).
_REACH_SHARE = 0.2
# The window start leads a standing robot by at most this much (m).
_MAX_LEAD = 0.1
# With a linear lag, the stop at the section's end is planned braking at this share of the
# deceleration bound (the rest is left for a robot ahead of its plan).
_STOP_SHARE = 0.8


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
    phase: Phase = Phase.TRACKING           # the follower's phase this tick (core.phases)
    reason: str = ''                        # why it stopped, for status no_progress

    @property
    def u(self) -> FloatArray:
        """Return the command as an array [v, w]."""
        return np.array([self.v, self.w])


@dataclass(frozen=True)
class _Tick:
    """One tick's inputs once gathered: what decides the phase, and what its step uses."""

    situation: Situation
    x0: FloatArray = field(default_factory=_empty)   # the state the plan starts from
    in_flight: FloatArray = field(default_factory=_empty)
    proj: Projection | None = None
    ref: PathReference | None = None
    limit: float | None = None                       # this tick's bound on |v| (m/s)


_INVALID_POSE = Situation(pose_valid=False)
_NO_PATH = Situation(has_path=False)


class PathFollower:
    """
    Follow a path with the linearized MPC; one ``compute`` call per control tick.

    ``solver`` replaces the OSQP MPC by any object with ``solve(MpcProblem) -> MpcSolution``
    and ``reset()``; it is rebuilt as ``type(solver)(cfg)`` when the configuration changes.
    """

    def __init__(self, cfg: MpcConfig | None = None, solver: MpcSolver | None = None) -> None:
        """Follow with ``cfg`` (default: ``MpcConfig()``) and ``solver`` (default: LinearMpc)."""
        self._cfg = cfg if cfg is not None else MpcConfig()
        self._phases = PhaseMachine(self._cfg)
        self._derive()
        self._solver = solver if solver is not None else LinearMpc(self._cfg)
        self._ref: PathReference | None = None
        self._goal_yaw: float | None = None
        self._u_prev = np.zeros(2)
        self._reset_progress()
        self._reset_drive_train()

    def _reset_drive_train(self) -> None:
        """Forget the commands in flight, the actual twist's estimate and the own clock."""
        self._state = StatePredictor()
        self._clock = 0.0               # the tick's time when ``compute`` is given no ``now``
        self._now = 0.0                 # this tick's time (s)

    def _derive(self) -> None:
        """Precompute what each tick needs from the configuration."""
        cfg = self._cfg
        dv, dw = cfg.input_steps
        self._limits = (dv, dw, cfg.v_lower, cfg.max_linear_vel, cfg.max_angular_vel,
                        cfg.wheel_separation / 2.0, cfg.max_wheel_speed)
        # Braking (|v| or |w| shrinking) is bounded by the decelerations (issue 16).
        self._brake = cfg.decel_steps if cfg.asymmetric_rates else None
        self._shape = cfg.shapes_commands
        # The robot moves at most max_linear_vel * dt a tick: the progress search looks ten
        # ticks of that ahead, at least 1 m, and never the horizon (a long one would reach
        # the far side of a crossing).
        self._ahead = max(1.0, 10.0 * cfg.max_linear_vel * cfg.dt)
        # The window start's least advance a tick and its most lead on the robot (m).
        self._creep = cfg.min_approach_linear_velocity * cfg.dt
        self._lead = min(cfg.horizon * self._creep, _MAX_LEAD)
        self._still_w = _STILL_TURN * cfg.max_angular_vel
        # The distance to the goal is worked out within this of the path's end (m).
        self._goal_reach = max(cfg.xy_goal_tolerance, cfg.required_movement_radius)
        # The lag-aware stop (``_stop_bound``): the lag, the planned and the most braking a
        # tick (m/s), and the speed bound (m/s) at and above which it binds nothing.
        brake_v = dv if self._brake is None else self._brake[0]
        self._stop_lag = (cfg.linear_time_constant, _STOP_SHARE * brake_v, brake_v,
                          max(cfg.max_linear_vel, abs(cfg.v_lower)))
        self._turn = turn_limits(cfg)
        self._turn_to_path = replace(
            self._turn, top=min(self._turn.top, cfg.rotate_to_heading_angular_vel))
        self._phases.configure(cfg)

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
        return self._phases.goal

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
        self._phases.reset()
        self._fallbacks = 0
        self._plan: FloatArray | None = None
        # The reference's own speed at the robot (m/s): each window may speed up from it at
        # most at the planning acceleration. None: start from the last command's |v|.
        self._ref_speed: float | None = None
        # Where the last window started, and the robot's progress then (m along the path).
        self._s_ref: float | None = None
        self._s_robot = 0.0
        self._answer = (0.0, 0.0)     # the follower's own last command (v, w)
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

        Every command sent is in flight for ``input_delay`` s (per axis: ``linear_delay``,
        ``angular_delay``), as the motion it produces (deadband and gain applied), and the
        prediction of the robot's state runs through them. ``compute`` records its own
        answer at its ``now``; a caller that sends something else (a zero for stale
        odometry, a blocked way) says so here; a command at the same ``t`` replaces the one
        recorded. Raises ``ValueError`` for a non-finite time or command.
        """
        t, v, w = float(t), float(v), float(w)
        if not (math.isfinite(t) and math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f'commanded: time and command must be finite, got {(t, v, w)}')
        self._state.commanded(t, *self._motion(v, w))

    def _motion(self, v: float, w: float) -> tuple[float, float]:
        """Return the motion a sent command (v, w) produces: the deadband cut, times the gain."""
        if not self._shape:
            return v, w
        cfg = self._cfg
        out = []
        for u, gain, band in ((v, cfg.linear_gain, cfg.linear_deadband),
                              (w, cfg.angular_gain, cfg.angular_deadband)):
            out.append(0.0 if abs(u) < band else u * gain)
        return out[0], out[1]

    def _command(self, v: float, w: float) -> tuple[float, float, float, float]:
        """
        Return the command that produces the planned motion (v, w), and the motion it does.

        The command is the motion over the gain; one inside the deadband is sent as the
        nearer of 0 and the edge (the motion the base can do that is closest to the plan: no
        chatter of a small correction at the edge, no stall of a slow approach). Returns
        (command v, w, motion v, w); without a gain or deadband both are (v, w).
        """
        if not self._shape:
            return v, w, v, w
        cfg = self._cfg
        out = []
        for u, gain, band in ((v, cfg.linear_gain, cfg.linear_deadband),
                              (w, cfg.angular_gain, cfg.angular_deadband)):
            c = u / gain
            if abs(c) < band:
                c = math.copysign(band, c) if abs(c) >= 0.5 * band else 0.0
            out.append(c)
        return out[0], out[1], *self._motion(out[0], out[1])

    def _sent(self, v: float, w: float) -> tuple[float, float]:
        """Keep the planned motion (v, w) as this tick's answer; return the command to send."""
        cv, cw, mv, mw = self._command(v, w)
        self._u_prev = np.array([mv, mw])
        self._answer = (mv, mw)
        self._state.commanded(self._now, mv, mw)
        return cv, cw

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
            the acceleration bounds start from the motion it produces (deadband and gain
            applied). By default they start from the previous answer.
        speed_limit : float, optional
            A bound on |v| for this tick (m/s; the obstacle check's allowed speed; inf or
            None: none). It bounds v at every step of the horizon and caps the window's
            reference speed; the acceleration bound still applies, except that a limit below
            what braking at max_linear_accel can reach from the last command wins (emergency
            braking: the obstacle check's limit normally leaves room to brake). Below 1e-3
            m/s (or NaN): a stop, status ``blocked``.
        twist : array_like, shape (2,), optional
            The measured actual (v, w) at ``stamp`` (m/s, rad/s; odometry's twist), blended
            with the prediction by ``odom_twist_blend`` where an entry is finite: the start
            of the lag states, or without a lag of the acceleration bounds; elsewhere (and
            without it) the follower predicts it from the commands sent. The goal counts as
            reached only while it is within ``trans_stopped_velocity`` /
            ``rot_stopped_velocity``, and a re-approach turns only once |v| is; without it
            (or NaN), the last command decides, as before.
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
            The command to send (m/s, rad/s: the planned motion over the gains, deadbands
            applied) and what the controller saw and planned; a zero command
            with a stop status for an invalid pose, no path, the goal, a failed solver or a
            blocked way (``speed_limit`` ~0) or no progress (``no_progress``, latched until a
            new path, ``reason`` says why); ``rotating_to_goal`` while turning in place to
            the goal heading (``set_path(goal_yaw=...)``), ``re_approaching`` while driving
            back to a goal passed or missed.

        """
        start = time.perf_counter()
        tick = self._observe(pose, last_command, speed_limit, twist, stamp, now)
        decision = self._phases.step(tick.situation)
        return self._run(decision, tick, start)

    def _observe(self, pose: ArrayLike, last_command: ArrayLike | None,
                 speed_limit: float | None, twist: ArrayLike | None, stamp: float | None,
                 now: float | None) -> _Tick:
        """
        Gather this tick's inputs: the clock, the last command, the state, the progress.

        The state is predicted to when the command takes effect (``StatePredictor``) and
        projected on the path (``_advance``); the result holds what the phase is decided from.
        """
        t_now = self._clock if now is None else _time(now)
        self._now = t_now = self._clock if t_now is None else t_now
        self._clock = t_now + self._cfg.dt
        if last_command is not None:
            lc = np.asarray(last_command, dtype=float).reshape(-1)
            if lc.shape == (2,) and np.all(np.isfinite(lc)):
                if self._shape:
                    lc = np.array(self._motion(float(lc[0]), float(lc[1])))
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
            return _Tick(_INVALID_POSE)
        if not (abs(px) <= MAX_COORDINATE and abs(py) <= MAX_COORDINATE and
                math.isfinite(pyaw)):                          # NaN fails every comparison
            return _Tick(_INVALID_POSE)
        ref = self._ref
        if ref is None:
            return _Tick(_NO_PATH)
        yaw = wrap_angle(pyaw)
        cfg = self._cfg
        t_pose = t_now if stamp is None else _time(stamp)
        t_pose = t_now if t_pose is None else t_pose
        in_flight = _empty()
        if cfg.plan_delay > 0.0 or cfg.lag_states or t_pose != t_now:
            x0, in_flight = self._state.predict(cfg, np.array([px, py, yaw]), twist, t_pose,
                                                t_now)
            px, py = float(x0[0]), float(x0[1])
            x0[2] = yaw = wrap_angle(float(x0[2]))
        else:
            x0 = np.array([px, py, yaw])
        if twist is not None and not cfg.lag_states:
            # The acceleration bounds start from the blend of the measured twist and the
            # command in effect (the lag states do so themselves, in the prediction).
            correction = self._state.twist_correction(cfg, twist, t_pose)
            if correction is not None:
                lo, hi = input_bounds(cfg)
                self._u_prev = np.minimum(np.maximum(self._u_prev + correction, lo), hi)
        proj = self._advance(ref, px, py)
        limit = self._speed_bound(speed_limit)
        dv, dw = self._limits[:2] if self._brake is None else self._brake
        pv, pw = (float(c) for c in self._u_prev.tolist())
        last = self._section == len(ref.sections) - 2
        near_end = last and proj.s >= ref.length - cfg.xy_goal_tolerance
        goal = ref.points[-1]
        to_goal = math.inf
        if last and proj.s >= ref.length - self._goal_reach:
            to_goal = _distance(px, py, goal)
        moving, turning = self._moving(twist)
        path_e = None
        if cfg.use_rotate_to_heading:
            path_yaw = float(np.interp(proj.s, ref.s, ref.heading))
            path_e = heading_error(path_yaw, float(x0[2]), pw)
        situation = Situation(
            blocked=limit is not None and limit < BLOCKED_SPEED, near_end=near_end,
            to_goal=to_goal if near_end else math.inf,
            level_with_goal=proj.s >= ref.length - 1e-6,
            slow=abs(pv) <= dv + 1e-9 and abs(pw) <= dw + 1e-9,
            heading_error=None if self._goal_yaw is None else
            heading_error(self._goal_yaw, float(x0[2]), pw),
            path_heading_error=path_e, moving=moving, turning=turning, t=t_now, x=px, y=py,
            yaw=float(x0[2]), goal_near=to_goal)
        return _Tick(situation, x0, in_flight, proj, ref, limit)

    def _run(self, decision: Decision, tick: _Tick, start: float) -> Command:
        """Run the phase's step; ``start``: the tick's perf_counter (s)."""
        phase = decision.phase
        if phase is Phase.TRACKING or phase is Phase.APPROACH:
            return self._track(tick, phase, start)
        if phase is Phase.ROTATE_TO_GOAL:
            return self._turn_to_goal(tick, start)
        if phase is Phase.ROTATE_TO_PATH:
            return self._turn_to_goal(tick, start, to_path=True)
        if phase is Phase.RE_APPROACH:
            return self._re_approach(tick, start)
        return self._stop(decision.status, start, tick.proj, tick.ref, phase, decision.reason)

    def _track(self, tick: _Tick, phase: Phase, start: float) -> Command:
        """Run the TRACKING and APPROACH step: the MPC along the path, its fallback, the guard."""
        cfg = self._cfg
        x0, proj, ref, limit = tick.x0, tick.proj, tick.ref, tick.limit
        brake = self._limits[0] if self._brake is None else self._brake[0]
        if limit is not None and abs(float(self._u_prev[0])) > limit + brake:
            # Emergency braking: the limit wins over the deceleration bound (the QP and the
            # guard start from the last command brought within one step of the limit).
            self._u_prev[0] = math.copysign(limit + brake, float(self._u_prev[0]))

        # The window speeds up from the reference's own speed, not the robot's: a robot that
        # lags (turning in place at a corner) must not hold its reference back, or the two
        # can wait for each other for good.
        speed = abs(float(self._u_prev[0])) if self._ref_speed is None else self._ref_speed
        s_ref = self._window_start(ref, proj.s)
        win = ref.window(s_ref, cfg.horizon, cfg.dt, float(x0[2]), speed=speed,
                         segment=proj.segment if s_ref == proj.s else None, limit=limit)
        self._ref_speed = abs(float(win.u_ref[0, 0]))
        x_ref = win.x_ref
        if cfg.path_approach_time > 0.0:
            x_ref = self._approach(x0, x_ref, win.u_ref)
        if cfg.reference_speed_ratio > 0.0:
            limit = self._reference_bound(win.u_ref, limit)
        sol = self._solver.solve(MpcProblem(x0=x0, x_ref=x_ref, u_ref=win.u_ref,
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
            return self._stop(Status.SOLVER_FAILED, start, proj, ref)
        v, w = self._guard(u)
        if limit is not None:
            v = min(max(v, -limit), limit)
        stop = self._stop_bound(x0, proj.s, ref)
        if stop is not None:
            v = min(max(v, -stop), stop)
        v, w = self._sent(v, w)
        twist_plan = _no_twist()
        if cfg.lag_states:
            predicted, twist_plan = predicted[:, :3], predicted[:, 3:]
        self._predicted = predicted
        return Command(v=v, w=w, status=status, predicted=predicted, reference=x_ref,
                       solve_time=time.perf_counter() - start,
                       cross_track_error=proj.cross_track, progress=proj.s,
                       path_length=ref.length, iterations=sol.iterations,
                       predicted_twist=twist_plan, in_flight=tick.in_flight, phase=phase)

    def _stop_bound(self, x0: FloatArray, s: float, ref: PathReference) -> float | None:
        """
        Return the bound on |v| (m/s) that stops the lagging robot at the section's end, or None.

        With a linear lag tau (and no lag: None), from the state ``x0`` predicted to when the
        command takes effect (the dead time is in it) at progress ``s``: commands u, u - b,
        u - 2b, ... down to 0 (b: ``_STOP_SHARE`` of the braking bound a tick) move a
        first-order lag by dt * (their sum) + tau * v_a, v_a the actual speed at ``x0`` (the
        lag's coast: what the robot still travels once commanded to zero). The bound is the
        largest u that travels the distance d left to the end of the section (the goal, or a
        cusp), dt (u^2 / 2b + u / 2) = d - tau |v_a|, so the robot comes to rest on the end
        rather than past it; never below braking one full step from the last command (the
        guard's bound), and 0 once the coast alone reaches the end. None too where it binds
        nothing (at or above the speed bounds: far from the end). It clamps the QP's answer
        after the guard (given to the QP and its window as a speed limit instead, it slowed
        the approach to a cusp more than it needs).
        """
        tau, b, brake, top = self._stop_lag
        if tau <= 0.0:
            return None
        left = float(ref.sections[self._section + 1]) - s - tau * abs(float(x0[3]))
        dt = self._cfg.dt
        u = 0.5 * (math.sqrt(b * b + 8.0 * b * left / dt) - b) if left > 0.0 else 0.0
        u = max(u, abs(float(self._u_prev[0])) - brake)
        return None if u >= top else u

    def _approach(self, x0: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> FloatArray:
        """
        Return the window's reference (N+1, 3) closing the robot's offset gradually.

        The robot's offset d across the path at the window's start is carried into the
        reference, decaying as d exp(-t / path_approach_time) along the horizon (t = k dt),
        the heading turned by the approach's own angle atan(d'(t) / v_ref): the reference
        converges on the path instead of asking to be on it at once (a short horizon with
        heavy position weights otherwise races straight at the path and arrives across it).
        """
        cfg = self._cfg
        yaw = x_ref[:, 2]
        nx, ny = -np.sin(yaw), np.cos(yaw)
        d0 = float(nx[0] * (x0[0] - x_ref[0, 0]) + ny[0] * (x0[1] - x_ref[0, 1]))
        t = cfg.dt * np.arange(len(x_ref))
        d = d0 * np.exp(-t / cfg.path_approach_time)
        out = x_ref.copy()
        out[:, 0] += d * nx
        out[:, 1] += d * ny
        # The approach angle: the offset's rate against the reference's speed along the path
        # (forwards or backwards), at least min_approach_linear_velocity.
        v = np.abs(np.append(u_ref[:, 0], u_ref[-1, 0]))
        v = np.maximum(v, cfg.min_approach_linear_velocity)
        sign = np.where(np.append(u_ref[:, 0], u_ref[-1, 0]) < 0.0, -1.0, 1.0)
        out[:, 2] += sign * np.arctan(-d / cfg.path_approach_time / v)
        return out

    def _reference_bound(self, u_ref: FloatArray, limit: float | None) -> float:
        """
        Return the bound on |v| of ``reference_speed_ratio`` (m/s), within ``limit``.

        The ratio times the window's fastest reference speed (at least
        min_approach_linear_velocity), never below what braking one step from the last
        command reaches (the QP stays feasible).
        """
        cfg = self._cfg
        fastest = max(float(np.max(np.abs(u_ref[:, 0]))), cfg.min_approach_linear_velocity)
        bound = max(cfg.reference_speed_ratio * fastest,
                    abs(float(self._u_prev[0])) - self._limits[0])
        return bound if limit is None else min(bound, limit)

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

    def _turn_to_goal(self, tick: _Tick, start: float, to_path: bool = False) -> Command:
        """
        Run the ROTATE_TO_GOAL step: turn in place to the goal heading (``rotate_to_goal``).

        ``to_path``: the ROTATE_TO_PATH step instead, to the path's heading at the robot's
        progress, at most rotate_to_heading_angular_vel (status ``ok``). With an angular lag
        either turn stops commanding early by the turn the lag still has in it.
        """
        cfg, x0, proj, ref = self._cfg, tick.x0, tick.proj, tick.ref
        pv, pw = (float(c) for c in self._u_prev.tolist())
        lag = cfg.angular_time_constant * float(x0[4]) if cfg.lag_states else 0.0
        if to_path:
            e, lim, status = tick.situation.path_heading_error, self._turn_to_path, Status.OK
            phase, centre = Phase.ROTATE_TO_PATH, x0
        else:
            e, lim, status = tick.situation.heading_error, self._turn, Status.ROTATING_TO_GOAL
            phase, centre = Phase.ROTATE_TO_GOAL, ref.points[-1]
        v, w, predicted = rotate_to_goal(x0, e, pv, pw, lim, cfg.horizon, lag)
        reference = np.tile([float(centre[0]), float(centre[1]), float(x0[2]) + e],
                            (cfg.horizon + 1, 1))
        v, w = self._sent(v, w)
        self._predicted = predicted
        return Command(v=v, w=w, status=status, predicted=predicted,
                       reference=reference, solve_time=time.perf_counter() - start,
                       cross_track_error=proj.cross_track, progress=proj.s,
                       path_length=ref.length, phase=phase)

    def _re_approach(self, tick: _Tick, start: float) -> Command:
        """
        Run the RE_APPROACH step: stop, turn to the goal, drive to it (``re_approach``).

        With a lag, the turn stops early by the turn it still has in it and the drive by the
        coast, as the final turn and the stop do.
        """
        cfg, x0, proj, ref = self._cfg, tick.x0, tick.proj, tick.ref
        pv, pw = (float(c) for c in self._u_prev.tolist())
        goal = ref.points[-1]
        g = (float(goal[0]), float(goal[1]))
        v_cap = min(cfg.desired_linear_vel, cfg.max_linear_vel)
        if tick.limit is not None:
            v_cap = min(v_cap, tick.limit)
        moving = tick.situation.moving or abs(pv) > self._limits[0] + 1e-9
        lag = (cfg.linear_time_constant * float(x0[3]),
               cfg.angular_time_constant * float(x0[4])) if cfg.lag_states else (0.0, 0.0)
        v, w, predicted = re_approach(
            x0, g, pv, pw, self._turn, (v_cap, cfg.max_linear_accel, cfg.allow_reversing),
            _REACH_SHARE * cfg.xy_goal_tolerance, moving, cfg.horizon, lag)
        reference = np.tile([g[0], g[1], float(x0[2])], (cfg.horizon + 1, 1))
        v, w = self._sent(v, w)
        self._predicted = predicted
        return Command(v=v, w=w, status=Status.RE_APPROACHING, predicted=predicted,
                       reference=reference, solve_time=time.perf_counter() - start,
                       cross_track_error=proj.cross_track, progress=proj.s,
                       path_length=ref.length, phase=Phase.RE_APPROACH)

    def _moving(self, twist: ArrayLike | None) -> tuple[bool, bool]:
        """Return whether odometry's twist is above the stopped velocities (v, w)."""
        if twist is None:
            return False, False
        try:
            mv, mw = (float(c) for c in np.asarray(twist, dtype=float).reshape(2))
        except (TypeError, ValueError):
            return False, False
        cfg = self._cfg          # NaN (not measured) fails both comparisons: not moving
        return abs(mv) > cfg.trans_stopped_velocity, abs(mw) > cfg.rot_stopped_velocity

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
        return proj

    def _guard(self, u: FloatArray) -> tuple[float, float]:
        """Last line of defence: a finite command within every bound, whatever the solver said."""
        dv, dw, v_lo, v_hi, w_max, half_b, wheel_max = self._limits
        pv, pw = self._u_prev.tolist()
        v, w = u.tolist()                                # Python numbers: cheap to compare
        v, w = float(v), float(w)
        if self._brake is None:
            v = min(max(v if math.isfinite(v) else 0.0, pv - dv), pv + dv)
            w = min(max(w if math.isfinite(w) else 0.0, pw - dw), pw + dw)
        else:
            # Braking towards zero at the deceleration, speeding up at the acceleration.
            bv, bw = self._brake
            v = min(max(v if math.isfinite(v) else 0.0, pv - (bv if pv > 0.0 else dv)),
                    pv + (bv if pv < 0.0 else dv))
            w = min(max(w if math.isfinite(w) else 0.0, pw - (bw if pw > 0.0 else dw)),
                    pw + (bw if pw < 0.0 else dw))
        v = min(max(v, v_lo), v_hi)
        w = min(max(w, -w_max), w_max)
        if wheel_max > 0.0:
            need = abs(v) + abs(w) * half_b
            if need > wheel_max:
                scale = wheel_max / need
                v, w = v * scale, w * scale
        return v, w

    def _stop(self, status: Status, start: float, proj: Projection | None = None,
              ref: PathReference | None = None, phase: Phase = Phase.STOPPED,
              reason: str = '') -> Command:
        """Return a zero command with ``status``; ``start``: the tick's perf_counter (s)."""
        if status in (Status.SOLVER_FAILED, Status.BLOCKED):
            self._plan = None
        self._u_prev = np.zeros(2)
        self._answer = (0.0, 0.0)
        self._ref_speed = 0.0
        self._predicted = _empty()
        self._state.commanded(self._now, 0.0, 0.0)
        if status in (Status.SOLVER_FAILED, Status.GOAL_REACHED):
            self._solver.reset()
        return Command(
            v=0.0, w=0.0, status=status, solve_time=time.perf_counter() - start,
            cross_track_error=proj.cross_track if proj is not None else float('nan'),
            progress=proj.s if proj is not None else 0.0,
            path_length=ref.length if ref is not None else 0.0, phase=phase, reason=reason)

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

"""First-order lags of the drive train: the model, the QP's lag states, the measured twist."""

import math

import numpy as np

from mpc_follower.core import LinearMpc, MpcConfig, MpcProblem, PathFollower, paths
from mpc_follower.core.closed_loop import run_scenario
from mpc_follower.core.drivetrain import lag_factors, lag_step, predict
from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams, UnicycleSim

KICK = 1.0         # rad/s


def test_the_lag_step_is_the_exact_first_order_response():
    tau, dt = np.array([0.25, 0.0]), 0.05
    a, c = lag_factors(tau, dt)
    assert a[1] == 0.0 and c[1] == 1.0                    # no lag: the command itself
    after, mean = lag_step((0.0, 0.3), (1.0, -0.5), dt, tau)
    assert math.isclose(after[0], 1.0 - math.exp(-dt / 0.25), rel_tol=1e-12)
    # The mean over the step: the integral of 1 - exp(-t / tau), divided by dt.
    integral = dt - 0.25 * (1.0 - math.exp(-dt / 0.25))
    assert math.isclose(mean[0], integral / dt, rel_tol=1e-12)
    assert after[1] == -0.5 and mean[1] == -0.5


def test_the_qp_predicts_what_its_plan_does_to_the_lagged_robot():
    # The QP's prediction (nominal plus its deviations) against the plan driven through the
    # nonlinear model: equal to the linearization's second order.
    cfg = MpcConfig(linear_time_constant=0.25, angular_time_constant=0.15)
    mpc = LinearMpc(cfg)
    n, dt = cfg.horizon, cfg.dt
    t = dt * np.arange(n + 1)
    x_ref = np.column_stack([0.5 * t, 0.1 * np.sin(t), np.arctan(0.1 * np.cos(t) / 0.5)])
    u_ref = np.tile([0.5, 0.0], (n, 1))
    x0 = np.array([0.0, 0.02, 0.05, 0.4, 0.1])
    for _ in range(3):                                # real-time iterations converge
        sol = mpc.solve(MpcProblem(x0=x0, x_ref=x_ref, u_ref=u_ref,
                                   u_prev=np.array([0.4, 0.1])))
        assert sol.ok and sol.x.shape == (n + 1, 5)
    pose, twist = x0[:3], x0[3:]
    for k in range(n):
        pose, twist, _ = predict(pose, twist, [(dt, tuple(sol.u[k]))], cfg.time_constants, dt)
        np.testing.assert_allclose(sol.x[k + 1, 3:], twist, atol=1e-6)
        np.testing.assert_allclose(sol.x[k + 1, :3], pose, atol=2e-4)


def test_one_axis_lagged_other_not():
    sc = make_scenario('figure_eight')
    plant = SimParams(linear_time_constant=0.3)
    cfg = sc.config.replace(linear_time_constant=0.3)
    aware = run_scenario(sc, config=cfg, sim=plant, substeps=10)
    ideal = run_scenario(sc, sim=SimParams(), substeps=10)

    def rms(result):
        e = tracking_errors(result.states, sc.path).cross_track[result.t >= sc.settle_time]
        return float(np.sqrt(np.mean(e * e)))

    assert aware.goal_reached and rms(aware) <= 2.0 * rms(ideal)


def test_the_measured_twist_is_used():
    # A slip of one wheel kicks the robot into a turn (its actual w jumps by KICK, the
    # commands do not know): told the measured twist, the controller sees the turn at once
    # and steers against it; predicting the twist from its commands alone, it sees only the
    # heading the turn has built up, a tick later and more, and strays further.
    tau = 0.25
    # The measurement taken outright (odom_twist_blend 1; the filter: test_core_drive_model).
    cfg = MpcConfig(linear_time_constant=tau, angular_time_constant=tau, odom_twist_blend=1.0)
    path = paths.figure_eight()

    def run(measured):
        robot = UnicycleSim(SimParams(actuator_time_constant=tau), (0.0, 0.0, math.pi / 4.0))
        follower = PathFollower(cfg)
        follower.set_path(path)
        poses = []
        for k in range(400):
            if k == 200:
                robot.disturb(robot.state.twist + (0.0, KICK))
            odom = robot.measure()
            cmd = follower.compute(odom.pose, twist=odom.twist if measured else None,
                                   stamp=k * cfg.dt, now=k * cfg.dt)
            if k == 200:
                first = cmd
            for _ in range(10):
                robot.step(cmd.u, cfg.dt / 10)
            poses.append(np.array(robot.state.pose))
        e = tracking_errors(np.array(poses[200:260]), path).cross_track
        return float(np.max(np.abs(e))), first

    with_twist, told = run(True)
    without, guessed = run(False)
    kick = told.predicted_twist[0, 1] - guessed.predicted_twist[0, 1]
    assert math.isclose(kick, KICK, rel_tol=0.05)      # the measurement, as it came
    assert with_twist < 0.8 * without                   # 19 mm against 26 mm

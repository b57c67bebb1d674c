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

"""Nav2 RPP's latency benchmark, ported: the harness, RPP's reproduction, this project's rows."""

import math

import numpy as np
import pytest

from mpc_follower.core.latency_benchmark import (arc, BenchmarkScenario, generate_path,
                                                 GoalChecker, LEGGED, LocalPlan, path_length,
                                                 PlanGeometry, run, s_curve_path, scenarios,
                                                 straight, swath_path)
from mpc_follower.tools.rpp_baseline import (AxisModel, BASELINE, COMP, COMP_TIGHT,
                                             LatencyCompensator)
from mpc_follower.tools.rpp_benchmark import (FollowerController, OVERSHOOT_PLANT,
                                              project_config, README, rpp)


def test_paths_are_the_benchmarks():
    swath, s_curve = swath_path(), s_curve_path()
    # 4 rows of 6 m, U-turns of radius 1, 1, 0.6 m (chords of a polygon, a little shorter);
    # quarter turns of 1.5, 1.5, 1, 1 and 4 x 0.7 m between 1 m straights.
    assert path_length(swath) == pytest.approx(24.0 + math.pi * 2.6, abs=0.01)
    assert path_length(s_curve) == pytest.approx(2.0 + math.pi / 2 * 7.8, abs=0.01)
    np.testing.assert_allclose(swath[0], [0.0, 0.0, 0.0])
    # The swath ends heading -x on the fourth row, its goal turned 90 degrees left of that.
    assert swath[-1, 1] == pytest.approx(5.2, abs=0.01)
    assert math.cos(swath[-1, 2] - (-math.pi / 2)) == pytest.approx(1.0)
    assert math.cos(s_curve[-1, 2]) == pytest.approx(1.0)
    swath_scenario, s_scenario = scenarios()
    assert swath_scenario.start_yaw == pytest.approx(math.pi / 2) and s_scenario.start_yaw == 0.0


def test_an_arc_is_a_polygon_of_its_radius_and_angle():
    """As upstream: each chord along the last heading, then the turn (its centre moves)."""
    path = generate_path([arc(1.0, math.pi / 2)])
    n = len(path) - 1
    assert n == math.floor(math.pi / 2 / 0.05)
    step = math.pi / 2 / n
    centre = (math.sin(step / 2.0), math.cos(step / 2.0))
    np.testing.assert_allclose(np.hypot(path[:, 0] - centre[0], path[:, 1] - centre[1]), 1.0,
                               atol=1e-12)
    assert path[-1, 2] == pytest.approx(math.pi / 2)


def test_distance_from_path_is_signed_and_searched_from_the_last_segment():
    g = PlanGeometry(generate_path([straight(3.0)]))
    d, i = g.distance_from_path((1.0, 0.2), 0, 1.0)
    assert d == pytest.approx(0.2) and i == 19
    d, _ = g.distance_from_path((1.0, -0.3), 0, 1.0)
    assert d == pytest.approx(-0.3)
    # Searched 0.98 m on from segment 0 (segments 0 to 19): x = 2.5 is nearest to its end.
    d, i = g.distance_from_path((2.5, 0.0), 0, 0.98)
    assert d == pytest.approx(1.5) and i == 19
    d, i = g.distance_from_path((2.5, 0.0), 30, 0.98)
    assert d == pytest.approx(0.0, abs=1e-12) and i in (49, 50)


def test_local_plan_starts_at_the_closest_pose_and_is_4_m_long():
    plan = generate_path([straight(10.0)])
    local = LocalPlan(plan)
    first = local.update((0.52, 0.1, 0.0))
    assert first[0, 0] == pytest.approx(0.5) and path_length(first) == pytest.approx(4.0)
    # The closest pose is searched 1 m on from the last one only.
    jumped = local.update((5.0, 0.0, 0.0))
    assert 1.4 < jumped[0, 0] < 1.5 + 1e-9
    end = LocalPlan(plan)
    for x in np.arange(0.0, 10.5, 0.5):
        last = end.update((x, 0.0, 0.0))
    assert len(last) == 2


def test_goal_checker_latches_the_position_and_needs_a_short_plan():
    checker = GoalChecker()
    goal = (1.0, 0.0, math.pi / 2)
    short = generate_path([straight(0.5)])
    long = generate_path([straight(2.0)])
    assert not checker.is_goal_reached((1.0, 0.0, math.pi / 2), goal, long)
    assert not checker.is_goal_reached((1.0, 0.0, 0.0), goal, short)     # heading off
    assert checker.is_goal_xy_reached((2.0, 0.0, 0.0), goal, short)      # latched
    assert checker.is_goal_reached((2.0, 0.0, math.pi / 2 - 0.2), goal, short)
    checker.reset()
    assert not checker.is_goal_xy_reached((2.0, 0.0, 0.0), goal, short)


def test_compensator_replays_the_commands_in_flight():
    model = AxisModel(delay=0.3)
    comp = LatencyCompensator(model, model)
    for i in range(20):
        comp.record(10.0 + 0.05 * i, 0.0 if i < 14 else 1.0, 0.0)
    pred = comp.predict((0.0, 0.0), 11.0, 11.0)
    assert pred.x == pytest.approx(0.3, abs=0.02) and pred.linear_vel == pytest.approx(1.0)
    lagged = AxisModel(delay=0.4, time_constant=0.2)
    comp = LatencyCompensator(lagged, lagged)
    comp.record(5.0, 1.0, 0.0)
    pred = comp.predict((0.0, 0.0), 10.0, 10.0)
    assert pred.linear_vel == pytest.approx(1.0 - math.exp(-2.0), abs=1e-3)
    assert pred.x == pytest.approx(0.4 - 0.2 * (1.0 - math.exp(-2.0)), abs=1e-3)


def test_deadband_shaping_rounds_w_and_modulates_v_to_its_average():
    assert LatencyCompensator.round_to_deadband(0.06, 0.1) == 0.1
    assert LatencyCompensator.round_to_deadband(-0.04, 0.1) == 0.0
    comp = LatencyCompensator(AxisModel(), AxisModel())
    out = [comp.modulate_deadband(0.02, 0.05) for _ in range(500)]
    assert set(out) <= {0.0, 0.05}
    assert np.mean(out) == pytest.approx(0.02, abs=1e-3)


def test_rotate_stopping_speed_leaves_the_lags_turn():
    a, tau, angle, w0 = 3.2, 0.3, 0.7, 1.0
    w = LatencyCompensator.rotate_stopping_speed(angle, a, tau, w0)
    assert w * w / (2 * a) + tau * w0 == pytest.approx(angle)
    assert LatencyCompensator.rotate_stopping_speed(0.2, a, tau, w0) == 0.0


@pytest.fixture(scope='module')
def s_curve():
    return next(s for s in scenarios() if s.name == 's_curve')


@pytest.fixture(scope='module')
def s_curve_rpp(s_curve):
    return {v.name: run(s_curve, LEGGED, rpp(LEGGED, v)) for v in (BASELINE, COMP_TIGHT)}


def test_rpp_reproduces_its_readme_on_the_s_curve(s_curve_rpp):
    """README: 5.9 cm uncompensated (L 0.6 m), 0.9 cm compensated (L 0.3 m), legged robot."""
    base, comp = s_curve_rpp[BASELINE.name], s_curve_rpp[COMP_TIGHT.name]
    assert base.success and comp.success
    readme_base = README[('s_curve', 'rms', 'uncompensated')] / 100.0
    readme_comp = README[('s_curve', 'rms', 'compensated')] / 100.0
    assert base.rms_cte == pytest.approx(readme_base, rel=0.15)
    assert comp.rms_cte == pytest.approx(readme_comp, rel=0.15)
    assert comp.rms_cte < 0.5 * base.rms_cte
    # Every tick and 2 s of settling (40 samples) are in the metric.
    assert len(base.trace) == round(base.time / 0.05) + 40
    assert base.rms_cte == pytest.approx(math.sqrt(np.mean(base.trace[:, 8] ** 2)))


def test_rpp_compensated_stops_its_final_turn_on_the_goal_heading():
    """The overshoot case (0.4 s + 0.4 s), on the swath's last row alone (a short run)."""
    plan = generate_path([straight(2.0)])
    plan[-1, 2] = math.pi / 2
    final_turn = BenchmarkScenario('final_turn', plan, 0.0, True)
    base = run(final_turn, OVERSHOOT_PLANT, rpp(OVERSHOOT_PLANT, BASELINE))
    comp = run(final_turn, OVERSHOOT_PLANT, rpp(OVERSHOOT_PLANT, COMP))
    assert base.success and comp.success
    assert math.degrees(base.goal_overshoot) > 10.0
    assert math.degrees(comp.goal_overshoot) < 1.0
    assert comp.final_yaw_error < 0.25


def test_this_projects_rows_are_computed(s_curve, s_curve_rpp):
    told = run(s_curve, LEGGED, FollowerController(project_config(LEGGED), 'told'))
    assert project_config(LEGGED).input_delay == 0.3
    assert len(told.trace) == round(told.time / 0.05) + 40
    assert np.all(np.isfinite(told.trace))
    assert 0.0 < told.rms_cte < s_curve_rpp[BASELINE.name].rms_cte

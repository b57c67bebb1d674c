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

"""The benchmark suites' pieces, in process (no timing is asserted: benchmarks are not tests)."""

from dataclasses import replace

import numpy as np

from mpc_follower.tools import benchmark
from mpc_follower.tools.benchmarks.checks import make_checks
from mpc_follower.tools.benchmarks.tick_time import path_length, resample, TimingRow
from mpc_follower.tools.benchmarks.tracking import TrackingRow
from mpc_follower.tools.benchmarks.versus import _VERSUS_CHILD


def row(solver, horizon, points, p50, p99):
    return TimingRow(solver=solver, horizon=horizon, points=points, ticks=100, p50_ms=p50,
                     p99_ms=p99, p99_steady_ms=p99, cpu_p99_ms=p99, max_ms=p99, mean_ms=p50,
                     solver_p50_ms=p50, solver_p99_ms=p99, command_p50_ms=p50,
                     iterations_p50=10.0, iterations_max=20, not_ok=0, completed=1.0)


def test_a_versus_child_finds_its_names_in_the_benchmark_module():
    for name in ('make_scenario', 'resample', 'path_length', 'time_config'):
        assert f'b.{name}(' in _VERSUS_CHILD
        assert callable(getattr(benchmark, name)), name


def test_resample_keeps_the_geometry():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    dense = resample(square, 201)
    assert dense.shape == (201, 2)
    assert abs(path_length(dense) - 2.0) < 1e-9
    np.testing.assert_allclose(dense[[0, 100, 200]], square, atol=1e-12)


def test_checks_compare_the_rows_of_one_run():
    rows = [row('linear', 10, 1000, 0.10, 0.20), row('linear', 20, 1000, 0.15, 0.30),
            row('nmpc', 20, 1000, 1.0, 2.0), row('linear', 20, 100000, 0.16, 0.31),
            row('linear', 10, 100000, 0.11, 0.21)]
    track = [TrackingRow('seed', 'linear', 20, 1e-4, 2e-4, 5.0, 100, True),
             TrackingRow('seed', 'nmpc', 20, 1e-4, 2e-4, 5.0, 100, True)]
    checks = {c.name: c for c in make_checks(rows, track, (1000, 100000), (10, 20))}
    assert checks['N=20, 1000 pts: linear tick p99 <= NMPC tick p99'].passed
    assert checks['N=20, 1000 pts: linear tick p99 <= 0.5 ms'].passed
    assert all(c.passed for c in checks.values()), checks
    slow = [replace(r, p99_ms=0.9) if (r.solver, r.horizon, r.points) == ('linear', 20, 1000)
            else r for r in rows]
    failed = {c.name for c in make_checks(slow, track, (1000, 100000), (10, 20))
              if not c.passed}
    assert failed == {'N=20, 1000 pts: linear tick p99 <= 0.5 ms'}

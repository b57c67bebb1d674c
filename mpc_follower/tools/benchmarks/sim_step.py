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
The simulator's step (``core.sim.UnicycleSim.step``) of several source trees, alternating.

Three plants: ideal; a 0.15 s dead time with 0.25 s lags; limits, gains, a deadband, a
braking limit and a lag. Each is stepped 4,000 times at 5 ms (ten steps of a 20 Hz tick, as
the drive-train tests run it) on a smooth command; every step is timed with
``time.perf_counter``. Each tree (a checkout of another commit, e.g. ``git worktree add
/tmp/base f7669bb~1``, and ``.``) runs in a subprocess with ``PYTHONPATH`` at that tree, the
trees taking turns (``--rounds``) so that all see the same machine load; the final poses of
the trees are compared too.

``python -m mpc_follower.tools.benchmarks.sim_step [TREE ...] [--rounds R]`` (default: ``.``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from typing import Sequence

import numpy as np

# One round in a subprocess: only names core.sim has had since the drive-train plant.
_CHILD = """
import json, time
import numpy as np
import mpc_follower
from mpc_follower.core.sim import SimParams, UnicycleSim
plants = {
    'ideal': SimParams(),
    'dead time + lag': SimParams(input_delay=0.15, linear_time_constant=0.25,
                                 angular_time_constant=0.25),
    'limits, gain, deadband, braking, lag': SimParams(
        max_linear_vel=1.0, max_angular_vel=2.0, max_linear_accel=1.0, max_angular_accel=3.0,
        max_linear_decel=0.5, linear_gain=0.9, angular_gain=1.1, linear_deadband=0.02,
        actuator_time_constant=0.1),
}
out = {'source': mpc_follower.__file__}
for name, params in plants.items():
    sim, times = UnicycleSim(params), []
    for k in range(4000):
        cmd = (0.5 * np.sin(0.01 * k), 0.8 * np.cos(0.013 * k))
        t0 = time.perf_counter()
        state = sim.step(cmd, 0.005)
        times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    out[name] = {'p50_us': float(np.median(us)), 'p99_us': float(np.percentile(us, 99)),
                 'end': [float(c) for c in (*state.pose, *state.twist)]}
print(json.dumps(out))
"""


def compare(trees: Sequence[str], rounds: int) -> list[list[dict]]:
    """Time the step for each tree, alternating; print the table and return the rounds."""
    results: list[list[dict]] = [[] for _ in trees]
    for _ in range(rounds):
        for i, tree in enumerate(trees):
            root = os.path.abspath(tree)
            out = subprocess.run([sys.executable, '-c', _CHILD], cwd=root, check=True,
                                 env=dict(os.environ, PYTHONPATH=root), capture_output=True,
                                 text=True).stdout
            results[i].append(json.loads(out.strip().splitlines()[-1]))
    plants = [k for k in results[0][0] if k != 'source']
    print(f'UnicycleSim.step at 5 ms, 4,000 steps a plant, median over {rounds} rounds '
          '(us):\n\n| plant | ' + ' | '.join(f'{t} p50 | {t} p99' for t in trees) + ' |')
    print('|' + '---|' * (1 + 2 * len(trees)))
    for plant in plants:
        cells = []
        for rows in results:
            cells += [f'{np.median([r[plant][key] for r in rows]):.1f}'
                      for key in ('p50_us', 'p99_us')]
        print(f'| {plant} | ' + ' | '.join(cells) + ' |')
    for plant in plants:
        ends = np.array([rows[0][plant]['end'] for rows in results])
        print(f'{plant}: final pose and twist differ between the trees by at most '
              f'{np.abs(ends - ends[0]).max():.3g}')
    for tree, rows in zip(trees, results):
        print(f'{tree}: {rows[0]["source"]}')
    return results


def main(args: Sequence[str] | None = None) -> int:
    """Run the comparison (command line above)."""
    parser = argparse.ArgumentParser(prog='sim_step', description=__doc__.strip().split('\n')[0])
    parser.add_argument('trees', nargs='*', default=['.'], help='source trees to compare')
    parser.add_argument('--rounds', type=int, default=3, help='subprocesses per tree')
    options = parser.parse_args(args)
    compare(options.trees, options.rounds)
    return 0


if __name__ == '__main__':
    sys.exit(main())

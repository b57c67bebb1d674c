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
The N = 20 tick time of several source trees, in alternating subprocesses.

Each tree (a checkout of another commit, e.g. ``git worktree add /tmp/base 95c6e37``, and
``.``) runs one timed lap per round in a subprocess with ``PYTHONPATH`` at that tree, the
trees taking turns, so that all of them see the same machine load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any, Sequence

import numpy as np

# One timed lap (as in ``main``) in a subprocess: uses only what benchmark.py has had since
# the tick-time table first appeared, so that older trees can run it too.
_VERSUS_CHILD = """
import json, sys
from dataclasses import asdict
import numpy as np
import mpc_follower
from mpc_follower.core.mpc import LinearMpc
from mpc_follower.tools import benchmark as b
horizon, points, repeats = (int(a) for a in sys.argv[1:4])
sc = b.make_scenario('figure_eight')
geometry = b.resample(sc.path, 20001)
spacing = b.path_length(geometry) / (points - 1)
cfg = sc.config.replace(horizon=horizon, path_resolution=max(spacing, 1e-4))
row = b.time_config('linear', LinearMpc, cfg, b.resample(geometry, points),
                    np.asarray(sc.start, dtype=float), repeats)
print(json.dumps({'source': mpc_follower.__file__, **asdict(row)}))
"""


def versus(trees: Sequence[str], rounds: int, repeats: int, horizon: int = 20,
           points: int = 1000) -> list[list[dict[str, Any]]]:
    """
    Time the same lap for each source tree, alternating; print and return each tree's rows.

    Parameters
    ----------
    trees : sequence of str
        The source trees (directories holding ``mpc_follower/``).
    rounds : int
        Subprocesses per tree; the trees take turns within each round.
    repeats : int
        Timed laps per subprocess.
    horizon : int
        The horizon N timed.
    points : int
        The timing path's number of points.

    Returns
    -------
    list of list of dict
        Per tree, one dict per round: ``TimingRow``'s fields (ms) and the ``source`` file
        imported (to show which tree ran).

    """
    results: list[list[dict[str, Any]]] = [[] for _ in trees]
    for r in range(rounds):
        for i, tree in enumerate(trees):
            root = os.path.abspath(tree)
            env = dict(os.environ, PYTHONPATH=root)
            out = subprocess.run(
                [sys.executable, '-c', _VERSUS_CHILD, str(horizon), str(points), str(repeats)],
                env=env, cwd=root, capture_output=True, text=True, check=True).stdout
            row = json.loads(out.strip().splitlines()[-1])
            results[i].append(row)
            print(f'round {r + 1} {tree}: p50 {row["p50_ms"]:.4f} ms, p99 {row["p99_ms"]:.4f} '
                  f'ms, CPU p99 {row["cpu_p99_ms"]:.4f} ms ({row["ticks"]} ticks, '
                  f'{row["source"]})', flush=True)
    print(f'\nN = {horizon}, {points} points, {rounds} rounds x {repeats} laps; median over '
          'rounds:\n\n| tree | p50 (ms) | p99 (ms) | CPU p99 (ms) |\n|---|---|---|---|')
    for tree, rows in zip(trees, results):
        figures = (np.median([r[key] for r in rows]) for key in ('p50_ms', 'p99_ms', 'cpu_p99_ms'))
        print(f'| {tree} | ' + ' | '.join(f'{f:.4f}' for f in figures) + ' |')
    return results

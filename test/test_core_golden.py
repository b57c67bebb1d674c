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
The controller's commands on every named scenario, against a recorded golden trace.

Two traces, per scenario of ``core.scenarios``, of every tick's command (v, w), status and
solver iterations of ``closed_loop.run_scenario``:

- ``test/data/golden_commands.npz``, recorded from commit 95c6e37 (before the core's
  restructuring): the controller of 0.3.0. The present code with ``config.LEGACY_0_3`` (the
  parameters added since, at their off values) must reproduce it, on 0.3.0's scenarios.
- ``test/data/golden_commands_defaults.npz``: the present defaults and scenarios, recorded
  when a default changed on purpose (use_rotate_to_heading on; the seed's smooth start).

A change that is meant to leave the controller's behaviour alone must reproduce both.
Regenerate the second (only when the behaviour is meant to change, and say so in the commit)
with::

    python test/test_core_golden.py --write

and compare the present code to both without pytest with ``python test/test_core_golden.py``.
"""

import argparse
import pathlib
import sys

import numpy as np
import pytest

from mpc_follower.core.closed_loop import ClosedLoopResult, run_scenario
from mpc_follower.core.config import LEGACY_0_3
from mpc_follower.core.scenarios import make_scenario, SCENARIO_NAMES

DATA = pathlib.Path(__file__).resolve().parent / 'data'
GOLDEN = DATA / 'golden_commands.npz'                  # 0.3.0's, with LEGACY_0_3
GOLDEN_DEFAULTS = DATA / 'golden_commands_defaults.npz'   # today's defaults
TRACES = {'legacy': (GOLDEN, True), 'defaults': (GOLDEN_DEFAULTS, False)}


def as_trace(result: ClosedLoopResult) -> dict[str, np.ndarray]:
    """Return a run's commands (K, 2), statuses (K,) as text and iterations (K,)."""
    return {'commands': result.commands,
            'statuses': np.array([str(s) for s in result.statuses]),
            'iterations': result.iterations.astype(np.int32)}


def trace(name: str, legacy: bool = False) -> dict[str, np.ndarray]:
    """Return the commands, statuses and iterations of a scenario (LEGACY_0_3 if asked)."""
    sc = make_scenario(name)
    return as_trace(run_scenario(sc, config=sc.config.replace(**LEGACY_0_3) if legacy
                                 else sc.config))


def record(path: pathlib.Path = GOLDEN_DEFAULTS) -> None:
    """Write every scenario's trace with today's defaults to ``path`` ('<scenario>/<field>')."""
    data = {f'{name}/{key}': value for name in SCENARIO_NAMES
            for key, value in trace(name).items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)


def load(name: str, path: pathlib.Path = GOLDEN) -> dict[str, np.ndarray]:
    """Return the recorded trace of scenario ``name``."""
    with np.load(path) as data:
        return {key: data[f'{name}/{key}'] for key in ('commands', 'statuses', 'iterations')}


# Rounding-level agreement: a 1-ulp change of every simulated state moves the commands of
# the scenarios without hard ticks by at most 6e-11.
ATOL = 1e-9
# A tick whose solve ran more than this many iterations (of solver_max_iter = 4000) is
# sensitive: OSQP stops at eps = 1e-4 while its iterates still move, so a 1-ulp change of its
# data moves its answer, and the hard ticks after it amplify that up to 1e5 times each. Only
# far_start has such ticks (its 8th: 1690 iterations); the largest deviation a 1-ulp change
# of the simulated states causes there afterwards is 2.5e-3 (m/s or rad/s).
SENSITIVE_ITERATIONS = 1000
# After a scenario's first sensitive tick the commands are compared to this (4x the 1-ulp
# figure above), the statuses exactly: a real change of the controller breaks either.
LOOSE_ATOL = 1e-2


def compare(name: str, got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> list[str]:
    """Return how ``got`` differs from ``want`` beyond the tolerances above (empty: agree)."""
    if len(got['commands']) != len(want['commands']):
        return [f'{name}: {len(got["commands"])} ticks, recorded {len(want["commands"])}']
    problems = []
    bad = np.flatnonzero(got['statuses'] != want['statuses'])
    if len(bad):
        problems.append(f'{name}: status differs first at tick {bad[0]}: '
                        f'{got["statuses"][bad[0]]} vs {want["statuses"][bad[0]]}')
    sensitive = np.flatnonzero(want['iterations'] > SENSITIVE_ITERATIONS)
    strict = sensitive[0] + 1 if len(sensitive) else len(want['commands'])
    diff = np.abs(got['commands'] - want['commands']).max(axis=1, initial=0.0)
    for lo, hi, tol in ((0, strict, ATOL), (strict, len(diff), LOOSE_ATOL)):
        over = lo + np.flatnonzero(diff[lo:hi] > tol)
        if len(over):
            problems.append(f'{name}: command differs by {diff[over[0]]:.3g} > {tol:g} first at '
                            f'tick {over[0]} (max {diff[lo:hi].max():.3g})')
    return problems


@pytest.mark.parametrize('which', sorted(TRACES))
@pytest.mark.parametrize('name', SCENARIO_NAMES)
def test_commands_match_the_golden_trace(name, which):
    path, legacy = TRACES[which]
    assert compare(name, trace(name, legacy), load(name, path)) == []


def test_the_new_defaults_change_what_they_should():
    # use_rotate_to_heading turns the far start (facing backwards) and the seed (45 degrees
    # off) in place first, and the seed's smooth start changes it further; the other
    # scenarios start on their path's heading: the same commands as 0.3.0's.
    for name in SCENARIO_NAMES:
        same = compare(name, load(name, GOLDEN_DEFAULTS), load(name, GOLDEN)) == []
        assert same == (name not in ('seed', 'far_start')), name


def test_the_comparison_accepts_rounding_and_rejects_a_changed_controller():
    from mpc_follower.core.model import exact_step

    def plant(x, u, dt):
        return np.nextafter(exact_step(x, u, dt), np.inf)       # every state 1 ulp up

    want = load('far_start')
    sc = make_scenario('far_start')
    got = as_trace(run_scenario(sc, config=sc.config.replace(**LEGACY_0_3), plant=plant))
    assert np.abs(got['commands'] - want['commands']).max() > 1e-6      # it is sensitive
    assert compare('far_start', got, want) == []
    # A controller 1 % different in one weight is caught.
    sc = make_scenario('square')
    base = sc.config.replace(**LEGACY_0_3)
    changed = base.replace(input_weights=(base.input_weights[0] * 1.01, base.input_weights[1]))
    assert compare('square', as_trace(run_scenario(sc, config=changed)), load('square')) != []


def main() -> int:
    """Command line: compare the present code to the golden trace, or rewrite it."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--write', action='store_true',
                        help=f"record the present code's trace to {GOLDEN_DEFAULTS}")
    if parser.parse_args().write:
        record()
        print(f'wrote {GOLDEN_DEFAULTS}')
        return 0
    problems = [f'{which}: {p}' for which, (path, legacy) in sorted(TRACES.items())
                for name in SCENARIO_NAMES
                for p in compare(name, trace(name, legacy), load(name, path))]
    print('\n'.join(problems) or 'all scenarios match both golden traces')
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())

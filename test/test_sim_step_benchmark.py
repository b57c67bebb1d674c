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

"""The simulator-step benchmark runs, prints its table and compares the trees' poses."""

from pathlib import Path

from mpc_follower.tools.benchmarks import sim_step

ROOT = Path(__file__).resolve().parents[1]


def test_two_runs_of_one_tree_print_the_table_and_agree(capsys):
    results = sim_step.compare([str(ROOT), str(ROOT)], rounds=1)
    out = capsys.readouterr().out
    assert '| plant |' in out and '| dead time + lag |' in out
    assert out.count('differ between the trees by at most 0\n') == 3, out
    for rows in results:
        assert rows[0]['source'] == str(ROOT / 'mpc_follower' / '__init__.py')
        assert all(rows[0][p]['p50_us'] > 0.0 for p in rows[0] if p != 'source')

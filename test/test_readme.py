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

"""The README is the front door: its commands exist and its parameter table is current."""

import pathlib
import re

from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.tools.params_doc import described_unit, parameter_table

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()
PARAMETERS = (ROOT / 'docs' / 'parameters.md').read_text()


def test_parameter_table_is_current():
    assert parameter_table() in PARAMETERS, \
        'docs/parameters.md table is stale: paste `python -m mpc_follower.tools.params_doc`'


def table_units() -> dict[str, str]:
    rows = re.findall(r'^\| `(\w+)` \| [^|]* \| ([^|]*) \|', PARAMETERS, re.M)
    return {name: unit.strip() for name, unit in rows}


def test_every_node_setting_with_a_unit_shows_it_in_the_table():
    units = table_units()
    for d in NodeSettings.describe():
        assert units[d['name']] == described_unit(d['description']), d['name']
    for name in ('odom_timeout', 'scan_timeout', 'transform_timeout', 'max_odom_latency'):
        assert units[name] == 's', (name, units[name])
    assert units['enable_stamped_cmd_vel'] == '-'


def test_described_unit_reads_the_bracket_at_the_end():
    assert described_unit('stale after this long [s], > 0') == 's'
    assert described_unit('a speed [m/s]') == 'm/s'
    assert described_unit('publish on ~/x [sic] every tick') == '-'
    assert described_unit('no unit at all') == '-'


def test_the_two_commands_exist_and_ci_runs_the_test_command():
    for script in re.findall(r'^bash (scripts/\S+\.sh)', README, re.M):
        assert (ROOT / script).is_file(), script
    assert 'bash scripts/demo.sh' in README and 'bash scripts/test.sh' in README
    ci = (ROOT / '.ci' / 'run').read_text()
    assert 'bash scripts/test.sh' in ci


def test_no_placeholders_left():
    assert not re.search(r'^[A-Z_]{6,}$', README, re.M), 'unfilled README placeholder'


def test_front_page_is_short_and_links_resolve():
    assert len(README.splitlines()) < 200
    for link in re.findall(r'\]\(((?:docs/)?[\w./-]+\.(?:md|png))\)', README):
        assert (ROOT / link).is_file(), link
    for doc in (ROOT / 'docs').glob('*.md'):
        for link in re.findall(r'\]\(([\w./-]+\.(?:md|png))\)', doc.read_text()):
            assert (doc.parent / link).is_file(), f'{doc.name}: {link}'

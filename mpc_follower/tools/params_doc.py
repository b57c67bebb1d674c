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

"""Print the controller's parameters as the README's markdown table (kept in sync by a test)."""

from __future__ import annotations

from typing import Any

from mpc_follower.core import MpcConfig


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, tuple):
        return '[' + ', '.join(f'{v:g}' for v in value) + ']'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, float):
        return f'{value:g}'
    return str(value)


def parameter_table() -> str:
    """Return every controller parameter (MpcConfig's and the node's) as a markdown table."""
    from mpc_follower.nodes.controller import NodeSettings

    lines = ['| parameter | default | unit | meaning |', '|---|---|---|---|']
    for d in MpcConfig.describe():
        text = d['description']
        if d['min'] is not None and d['max'] is not None:
            text += f" ({d['min']:g} to {d['max']:g})"
        lines.append(f"| `{d['name']}` | {_fmt(d['default'])} | {d['unit'] or '-'} | "
                     f"{text.replace('|', '&#124;')} |")
    for d in NodeSettings.describe():
        text = d['description'] + (' (read-only: set at start-up)' if d.get('read_only') else '')
        unit = 's' if d['name'] == 'odom_timeout' else '-'
        lines.append(f"| `{d['name']}` | {_fmt(d['default'])} | {unit} | "
                     f"{text.replace('|', '&#124;')} |")
    return '\n'.join(lines) + '\n'


def main() -> None:
    """Print the table."""
    print(parameter_table(), end='')


if __name__ == '__main__':
    main()

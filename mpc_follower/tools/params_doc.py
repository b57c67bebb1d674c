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
Print a node's parameters as a markdown table (the controller's is in README.md, a test checks).

``python -m mpc_follower.tools.params_doc [--node NODE] [--output FILE]``: the controller's
table (MpcConfig's fields and the node's own, ``nodes/parameter_schema.py``) or that of
``sim``, ``path_publisher``, ``recorder`` (their ``PARAMETERS``), on stdout or written to FILE.
"""

from __future__ import annotations

import argparse
import importlib
import re
from typing import Any, Sequence

from mpc_follower.core import MpcConfig
from mpc_follower.core.collision import CollisionConfig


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


# The unit a node setting's description ends its meaning with: '... [s], > 0' or '... [s]'.
_DESCRIBED_UNIT = re.compile(r' \[([^\]]+)\](?:,[^\[]*)?$')


def described_unit(description: str) -> str:
    """Return the unit that ``description`` names in brackets at its end, '-' for none."""
    found = _DESCRIBED_UNIT.search(description)
    return found.group(1) if found else '-'


def parameter_table() -> str:
    """Return every controller parameter (MpcConfig's, the node's, the robot's shape)."""
    from mpc_follower.nodes.parameter_schema import NodeSettings

    lines = ['| parameter | default | unit | meaning |', '|---|---|---|---|']
    for d in MpcConfig.describe() + CollisionConfig.describe():
        text = d['description']
        if d['min'] is not None and d['max'] is not None:
            text += f" ({d['min']:g} to {d['max']:g})"
        lines.append(f"| `{d['name']}` | {_fmt(d['default'])} | {d['unit'] or '-'} | "
                     f"{text.replace('|', '&#124;')} |")
    for d in NodeSettings.describe():
        text = d['description'] + (' (read-only: set at start-up)' if d.get('read_only') else '')
        unit = described_unit(d['description'])
        lines.append(f"| `{d['name']}` | {_fmt(d['default'])} | {unit} | "
                     f"{text.replace('|', '&#124;')} |")
    return '\n'.join(lines) + '\n'


def node_parameter_table(node: str) -> str:
    """Return the parameters of node ``node`` (its module's ``PARAMETERS``) as a table."""
    if node == 'controller':
        return parameter_table()
    module = importlib.import_module(f'mpc_follower.nodes.{node}')
    lines = ['| parameter | default | meaning |', '|---|---|---|']
    for name, default, text in module.PARAMETERS:
        value = tuple(default) if isinstance(default, list) and \
            all(isinstance(v, float) for v in default) else default
        lines.append(f"| `{name}` | {_fmt(value)} | {text.replace('|', '&#124;')} |")
    return '\n'.join(lines) + '\n'


NODES = ('controller', 'sim', 'path_publisher', 'recorder')


def main(argv: Sequence[str] | None = None) -> int:
    """Print (or write) the table."""
    parser = argparse.ArgumentParser(prog='params_doc', description=__doc__.split('\n\n')[0])
    parser.add_argument('--node', choices=NODES, default='controller',
                        help='whose parameters (default: controller)')
    parser.add_argument('-o', '--output', help='write the table to this file, not stdout')
    args = parser.parse_args(argv)
    table = node_parameter_table(args.node)
    if args.output:
        with open(args.output, 'w', encoding='utf-8') as f:
            f.write(table)
    else:
        print(table, end='')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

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
The params file ``tune`` starts from: the robot's limits and what the controller is told.

A ROS 2 params file (``config/mpc_follower.yaml``, or the fragment ``identify`` prints): the
node entry is ``mpc_follower`` or ``/**`` (either with ``ros__parameters``), or the only
entry. Its MpcConfig fields make the base configuration (every field not tuned keeps its
value); the node's own settings (``odom_timeout``, ...) are not the controller's model and
are left out. The drive-train values among all of them (also those this controller does not
model yet, e.g. gains) are the nominal plant (``plant``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import yaml

from mpc_follower.core.config import MpcConfig

NODE_KEYS = ('mpc_follower', '/**')


class InputError(ValueError):
    """An input file or flag that cannot be used (the message says which and why)."""


@dataclass(frozen=True)
class ParamsFile:
    """The base configuration and the file's controller values by name."""

    config: MpcConfig
    values: Mapping[str, Any]      # the MpcConfig fields the file set
    source: str
    parameters: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # all of them


def node_parameters(doc: Any, source: str) -> Mapping[str, Any]:
    """Return the ``ros__parameters`` mapping of the controller's entry of a params file."""
    if not isinstance(doc, Mapping) or not doc:
        raise InputError(f'{source}: expected a params file (node: ros__parameters: ...)')
    key: Optional[str] = next((k for k in NODE_KEYS if k in doc), None)
    if key is None:
        if len(doc) != 1:
            raise InputError(f'{source}: no {" or ".join(NODE_KEYS)} entry among {list(doc)}')
        key = next(iter(doc))
    entry = doc[key]
    if not isinstance(entry, Mapping) or not isinstance(entry.get('ros__parameters'), Mapping):
        raise InputError(f'{source}: {key}: expected a ros__parameters mapping')
    return entry['ros__parameters']


def read_yaml(path: Path, what: str) -> Any:
    """Return the YAML document of ``path``; raise ``InputError`` naming the problem."""
    try:
        return yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except OSError as exc:
        raise InputError(f'{path}: cannot read {what}: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise InputError(f'{path}: {what} is not valid YAML: {exc}') from None


def read_yaml_mapping(path: Path, what: str) -> Mapping[str, Any]:
    """Return the YAML mapping of ``path`` (empty: {}); raise ``InputError`` if not one."""
    doc = read_yaml(path, what) or {}
    if not isinstance(doc, Mapping):
        raise InputError(f'{path}: expected a mapping of {what}')
    return doc


def load_params_file(path: Optional[Path]) -> ParamsFile:
    """Read the params file (None: the defaults); raise ``InputError`` naming the problem."""
    if path is None:
        return ParamsFile(MpcConfig(), {}, 'defaults')
    params = node_parameters(read_yaml(path, 'the params file'), str(path))
    fields = {f.name for f in dataclasses.fields(MpcConfig)}
    values = {k: v for k, v in params.items() if k in fields}
    try:
        config = MpcConfig.from_mapping(values)
    except ValueError as exc:
        raise InputError(f'{path}: {exc}') from None
    return ParamsFile(config, values, str(path), dict(params))

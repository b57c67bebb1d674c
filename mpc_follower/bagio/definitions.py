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
Message definitions, type hashes and message classes of installed ROS interface packages.

Definitions come from the ``share/<pkg>/msg/<Type>.msg`` files of the installed interface
packages, with their nested types appended the way rosbag2 does it (a line of 80 ``=``, then
``MSG: pkg/Type``, then that type's text). Type hashes (``RIHS01_...``) come from the
``share/<pkg>/msg/<Type>.json`` type descriptions that the interface packages ship.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path
import re
import sys
from typing import Any

_DELIMITER = '=' * 80
_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# A field's type at the start of a line: 'pkg/Type', 'Type', with an optional array suffix.
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z][A-Za-z0-9_/]*)(?:\[[^\]]*\])?\s+', re.MULTILINE)
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:([A-Za-z][A-Za-z0-9_]*)/)?'
                        r'([A-Za-z][A-Za-z0-9_]*)$')
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No ``.msg`` file could be found for a message type."""


def find_share_directory(package: str) -> Path:
    """
    Return ``share/<package>`` of an installed ROS package.

    Uses the ament index (``AMENT_PREFIX_PATH``) when it is set, and otherwise the prefix of
    this Python environment, where the ros-jazzy wheels install their ``share/`` folders.
    Raises DefinitionNotFoundError if the package is nowhere.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    for prefix in [*prefixes, sys.prefix]:
        candidate = Path(prefix) / 'share' / package
        if candidate.is_dir():
            return candidate
    raise DefinitionNotFoundError(f'package {package!r} not found (AMENT_PREFIX_PATH, '
                                  f'{sys.prefix}/share)')


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, 'msg', Type)``.

    Raises ValueError for anything else.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f'not a ROS type name: {type_name!r}')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def _interface_file(type_name: str, suffix: str) -> Path:
    package, namespace, name = split_type_name(type_name)
    path = find_share_directory(package) / namespace / f'{name}{suffix}'
    if not path.is_file():
        raise DefinitionNotFoundError(f'no {path.name} for {type_name} in {path.parent}')
    return path


def msg_dependencies(text: str, package: str) -> list[str]:
    """
    Return the nested message types a ``.msg`` text uses, as sorted ``pkg/Type`` names.

    Primitive types are skipped, a type without package is in ``package`` (except a bare
    ``Header``, which is ``std_msgs/Header``), and comment lines are ignored.
    """
    dependencies = set()
    for match in _FIELD_TYPE.finditer(text):
        base = match.group(1)
        if base in _PRIMITIVE_TYPES:
            continue
        if '/' in base:
            parts = base.split('/')
            dependencies.add(f'{parts[0]}/{parts[-1]}')
        elif base == 'Header':
            dependencies.add('std_msgs/Header')
        else:
            dependencies.add(f'{package}/{base}')
    return sorted(dependencies)


def message_definition(type_name: str) -> str:
    """
    Return the full ``ros2msg`` definition text of a message type, as rosbag2 stores it.

    The type's own ``.msg`` text, then for each nested type (depth first, each once) a
    newline, a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text.
    Raises DefinitionNotFoundError if a ``.msg`` file is missing.
    """
    seen: set[str] = set()

    def expand(name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFoundError(f'message definition of {type_name} nests too deep')
        package = split_type_name(name)[0]
        text = _interface_file(name, '.msg').read_text(encoding='utf-8')
        result = text
        for dependency in msg_dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                result += f'\n{_DELIMITER}\nMSG: {dependency}\n' + expand(dependency, depth - 1)
        return result

    return expand(type_name, _MAX_DEPTH)


def type_description_hash(type_name: str) -> str:
    """Return the ``RIHS01_<hex>`` type hash of a type from its shipped ``.json``, or ''."""
    package, namespace, name = split_type_name(type_name)
    full_name = f'{package}/{namespace}/{name}'
    try:
        description = json.loads(_interface_file(type_name, '.json').read_text('utf-8'))
    except (DefinitionNotFoundError, OSError, ValueError):
        return ''
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return str(entry.get('hash_string', ''))
    return ''


def message_class(type_name: str) -> Any:
    """Return the installed Python class of a ROS message type (``pkg/msg/Type``, ``pkg/Type``)."""
    package, namespace, name = split_type_name(type_name)
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)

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

"""Offered QoS profiles as rosbag2 (metadata version 9) writes them, and parsing them back."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import yaml

# rosbag2 writes an infinite QoS duration as this (sec, nsec) pair.
INFINITE_DURATION_NS = 9223372036854775807


def duration_dict(nanoseconds: int) -> dict[str, int]:
    """Return a QoS duration as rosbag2's ``{'sec', 'nsec'}`` mapping."""
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    if nanoseconds >= INFINITE_DURATION_NS:
        sec, nsec = divmod(INFINITE_DURATION_NS, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(*, history: str, depth: int, reliability: str, durability: str,
             deadline_ns: int = INFINITE_DURATION_NS, lifespan_ns: int = INFINITE_DURATION_NS,
             liveliness: str = 'automatic',
             liveliness_lease_duration_ns: int = INFINITE_DURATION_NS,
             avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """
    Return one offered QoS profile as rosbag2 (metadata version 9) serializes it.

    Policy names are the lower-case rmw names ('keep_last', 'reliable', 'best_effort',
    'transient_local', 'volatile', 'automatic', 'unknown', ...).
    """
    return {
        'history': history.lower(),
        'depth': int(depth),
        'reliability': reliability.lower(),
        'durability': durability.lower(),
        'deadline': duration_dict(deadline_ns),
        'lifespan': duration_dict(lifespan_ns),
        'liveliness': liveliness.lower(),
        'liveliness_lease_duration': duration_dict(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_profiles_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Return offered QoS profiles as the YAML string of the MCAP channel metadata."""
    if not profiles:
        return ''
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False,
                          sort_keys=False).strip()


def parse_qos_profiles(value: Any) -> list[dict[str, Any]]:
    """Return offered QoS profiles from a YAML string or a list (either metadata style)."""
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError:
            return []
    if not isinstance(value, list):
        return []
    return [dict(p) for p in value if isinstance(p, Mapping)]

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

"""The main figures of a metrics document as an aligned text table, each in sensible units."""

from __future__ import annotations

from typing import Any, Mapping

from mpc_follower.tools.units import format_quantity as q


def format_table(document: Mapping[str, Any]) -> str:
    """
    Return the main metrics of a metrics document as an aligned two-column text table.

    ``document`` is what ``metrics.compute_metrics`` returns (SI units: m, s, rad, Hz);
    every figure is printed by ``units.format_quantity`` (mm/cm/m, ms/s, deg).
    """
    tr = document['tracking']
    cmd = document['commands']
    solve = document['controller']['solve_time']
    viol = document['bound_violations']
    bounds = document['bounds']
    after = document['after_goal']
    rows = [
        ('odometry samples (tracked)', q(tr['samples'])),
        ('duration', q(tr['duration'], 's')),
        ('path length', q(tr['path_length'], 'm')),
        ('distance travelled', q(tr['distance_travelled'], 'm')),
        ('cross-track error RMS', q(tr['cross_track_rms'], 'm')),
        ('cross-track error max', q(tr['cross_track_max'], 'm')),
        ('heading error RMS', q(tr['heading_rms'], 'rad')),
        (f'time to converge (< {q(tr["convergence_threshold"], "m")})',
         q(tr['convergence_time'], 's')),
        ('cross-track RMS after convergence', q(tr['cross_track_rms_converged'], 'm')),
        ('cross-track max after convergence', q(tr['cross_track_max_converged'], 'm')),
        (f'goal reached (within {q(tr["goal_tolerance"], "m")})', q(tr['goal_reached'])),
        ('time to goal', q(tr['time_to_goal'], 's')),
        ('final distance to goal', q(tr['final_distance_to_goal'], 'm')),
        ('after the goal (not tracked)',
         f"{q(after['samples'])} samples, {q(after['duration'], 's')}"),
        ('controller says goal reached', q(document['controller']['goal_reached'])),
        ('commands (while on the path)', q(cmd['count'])),
        ('command rate', q(cmd['rate_hz'], 'Hz')),
        ('command interval std (jitter)', q(cmd['interval_std'], 's')),
        ('command interval p99', q(cmd['interval_p99'], 's')),
        ('command interval max', q(cmd['interval_max'], 's')),
        ('command times from', str(cmd.get('clock', '-'))),
        ('solve time p50', q(solve['p50'], 's')),
        ('solve time p99', q(solve['p99'], 's')),
        ('solve time max', q(solve['max'], 's')),
        (f'bounds ({bounds["source"]})',
         f'v in [{q(bounds["min_linear_vel"])}, {q(bounds["max_linear_vel"])}] m/s, '
         f'|w| <= {q(bounds["max_angular_vel"])} rad/s'),
        ('commands beyond bounds (v / w)',
         f'{q(viol["total"])} ({q(viol["linear"])} / {q(viol["angular"])})'),
    ]
    if 'min_clearance' in document:
        near = document['clearance']
        source = document['clearance_source']
        rows += [
            ('minimum clearance' + (f' (from the {source})' if source else ''),
             q(document['min_clearance'], 'm')
             + (f' at {q(near["min_clearance_time"], "s")}'
                if near['min_clearance_time'] is not None else '')),
            (f'robot radius ({near["robot_radius_source"]})', q(near['robot_radius'], 'm')),
            ('time blocked', q(document['time_blocked'], 's')),
            ('contacts (from the sim)', q(document['contacts'])),
        ]
    width = max(len(name) for name, _ in rows)
    return '\n'.join(f'{name:<{width}}  {value}' for name, value in rows)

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
``identify BAG``: the drive train's dead time and time constants from a recorded run.

BAG is a bag directory or ``.mcap`` file (ours or any other) with commands (``cmd_vel``,
geometry_msgs/Twist or TwistStamped) and odometry (nav_msgs/Odometry with a twist). Topics
are found by type (``analysis.load.choose_topics``) unless given, and every time is put on
the odometry stamps' clock (``analysis.load``: header stamps where there are any, else the
recording times). The fit (``core.identification.identify``) estimates, per axis, the dead
time, first-order time constant, gain and deadband from commanded to measured twist, with
95 % intervals and the fit quality (normalized RMS residual, R²), a shared dead time, and
where the motors saturate (the acceleration speeding up and braking, or the most the run
asked for without saturating). It prints them, a warning where the base is not exactly the
model (naming the likely cause: an acceleration limit, a filtered twist, another publisher
on the command topic), and a params-file fragment for the controller node
(``mpc_follower:``, so that the sim's own parameters are not set): the values identified,
each under the controller's name, with a comment on those the controller does not declare
(yet): a node ignores parameters it does not declare. A negative dead time (odometry
stamped late) is given to the controller as 0.

Exit codes: 0 both axes identified; 2 the run cannot tell one or both (the reason is
printed; what can be told still is); 1 the bag cannot be read.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
import sys
from typing import Any, Optional, Sequence

import yaml

from mpc_follower.bagio.metadata import read_metadata
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.identification import (AxisFit, Identification, identify,
                                              IdentifySettings, UNITS)
from mpc_follower.tools.analysis.load import BagError, load_bag
from mpc_follower.tools.units import format_quantity

NODE_NAME = 'mpc_follower'
EXIT_OK, EXIT_ERROR, EXIT_CANNOT_TELL = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    parser = argparse.ArgumentParser(
        prog='identify', description=__doc__.split('\n\n')[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Record a run with `excite` (or any driving) and `recorder`, then '
               '`identify BAG`. Exit code 0: identified; 2: the run cannot tell; 1: error.')
    parser.add_argument('bag', type=Path, help='bag directory or .mcap file')
    parser.add_argument('--cmd-topic', help='command topic (default: found by type, '
                        'preferring cmd_vel)')
    parser.add_argument('--odom-topic', help='odometry topic (default: found by type)')
    parser.add_argument('--start', type=float, default=None,
                        help='fit from this many seconds after the first odometry')
    parser.add_argument('--end', type=float, default=None,
                        help='fit up to this many seconds after the first odometry')
    parser.add_argument('--max-delay', type=float, default=IdentifySettings.max_delay,
                        help='longest dead time searched (s, default %(default)s)')
    parser.add_argument('--max-time-constant', type=float,
                        default=IdentifySettings.max_time_constant,
                        help='longest time constant searched (s, default %(default)s)')
    parser.add_argument('--cmd-timeout', type=float, default=IdentifySettings.cmd_timeout,
                        help="the base's command timeout: an older command counts as zero "
                        '(s, <= 0 never, default %(default)s)')
    parser.add_argument('--json', type=Path, help='write the result as JSON to this file')
    return parser


def _seconds(value: float) -> str:
    return format_quantity(value, 's') if math.isfinite(value) else 'n/a'


def _interval(iv: tuple[float, float]) -> str:
    return f'[{_seconds(iv[0])}, {_seconds(iv[1])}]'


def _value(value: float, unit: str) -> str:
    return f'{value:.3g} {unit}' if math.isfinite(value) else 'n/a'


def _saturation(fit: AxisFit) -> str:
    unit = UNITS[fit.axis] + '²'
    parts = []
    for what, found, demanded in (('speeding up', fit.saturation_accel, fit.demanded_accel),
                                  ('braking', fit.saturation_decel, fit.demanded_decel)):
        if math.isfinite(found):
            parts.append(f'{what} at {_value(found, unit)}')
        else:
            parts.append(f'{what} none up to {_value(demanded, unit)} (the most this run '
                         'asked for)')
    return ', '.join(parts)


def format_axis(fit: AxisFit) -> str:
    """Return the lines printed for one axis."""
    unit = UNITS[fit.axis]
    head = f'{fit.axis}: ' + ('identified' if fit.identified else f'cannot tell: {fit.reason}')
    lines = [head]
    if math.isfinite(fit.delay):
        lines.append(f'  dead time       {_seconds(fit.delay):>10}  95 % '
                     f'{_interval(fit.delay_interval)}')
        lines.append(f'  time constant   {_seconds(fit.time_constant):>10}  95 % '
                     f'{_interval(fit.time_constant_interval)}')
        lines.append(f'  gain            {fit.gain:>10.3f}  95 % [{fit.gain_interval[0]:.3f}, '
                     f'{fit.gain_interval[1]:.3f}]')
        if fit.deadband > 0.0:
            lines.append(f'  deadband        {_value(fit.deadband, unit):>10}  95 % '
                         f'[{fit.deadband_interval[0]:.3g}, {fit.deadband_interval[1]:.3g}]')
        else:
            lines.append(f'  deadband        none seen (below the smallest command, '
                         f'{_value(fit.smallest_command, unit)})')
        lines.append(f'  saturation      {_saturation(fit)}')
        lines.append(f'  fit             R² {fit.r_squared:.3f}, normalized RMS residual '
                     f'{fit.nrms:.3f} (RMS {fit.rms_residual:.3g} {unit}), residual '
                     f'autocorrelation {fit.residual_autocorrelation:.2f}; model: {fit.model}')
    lines.append(f'  excitation      command std {fit.cmd_std:.3g} {unit}, {fit.steps} steps, '
                 f'{fit.samples} odometry samples')
    if math.isfinite(fit.max_accel):
        lines.append(f'  largest accel   {fit.max_accel:.3g} {unit}² (measured twist)')
    if fit.warning:
        lines.append(f'  warning: {fit.warning}')
    return '\n'.join(lines)


def proposed_parameters(result: Identification) -> list[tuple[str, float, str]]:
    """Return ``(name, value, comment)`` of each controller parameter identified."""
    out: list[tuple[str, float, str]] = []
    if math.isfinite(result.delay):
        out.append(('input_delay', max(0.0, result.delay), 'shared by both axes'))
    for fit in result.axes:
        if not fit.identified:
            continue
        a = fit.axis
        out.append((f'{a}_time_constant', fit.time_constant, ''))
        out.append((f'{a}_delay', max(0.0, fit.delay), ''))
        out.append((f'{a}_gain', fit.gain, ''))
        out.append((f'{a}_deadband', fit.deadband, '' if fit.deadband > 0.0 else
                    f'none seen down to {fit.smallest_command:.3g} {UNITS[a]}'))
    for fit in result.axes:
        if not fit.identified:
            continue
        unit = UNITS[fit.axis] + '²'
        for name, found, demanded in (
                (f'max_{fit.axis}_accel', fit.saturation_accel, fit.demanded_accel),
                (f'max_{fit.axis}_decel', fit.saturation_decel, fit.demanded_decel)):
            if math.isfinite(found):
                out.append((name, found, 'where the base saturates'))
            else:
                out.append((name, math.nan, f'not proposed: no saturation up to '
                            f'{_value(demanded, unit)}, the most this run asked for'))
    return out


def params_fragment(result: Identification) -> Optional[str]:
    """Return the controller's params-file fragment of what was identified, or None."""
    values = proposed_parameters(result)
    if not any(math.isfinite(v) for _, v, _ in values):
        return None
    declared = {f.name for f in dataclasses.fields(MpcConfig)}
    unused = [name for name, value, _ in values if math.isfinite(value)
              and name not in declared]
    lines = []
    if unused:
        lines.append('# not yet parameters of the controller (issue 16), ignored by it until '
                     'it declares them: ' + ', '.join(unused))
    lines += [f'{NODE_NAME}:', '  ros__parameters:']
    for name, value, comment in values:
        if not math.isfinite(value):
            lines.append(f'    # {name}: {comment}')
            continue
        notes = [c for c in (comment, '' if name in declared else 'not yet used')
                 if c]
        lines.append(f'    {name}: {value:.3f}' + (f'  # {"; ".join(notes)}' if notes else ''))
    return '\n'.join(lines)


def command_publishers(bag: Path, topic: Optional[str]) -> Optional[int]:
    """Return how many publishers the bag's metadata lists for ``topic`` (None: unknown)."""
    info = read_metadata(bag if bag.is_dir() else bag.parent)
    if not info or topic is None:
        return None
    for entry in info.get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata') or {}
        if meta.get('name') != topic:
            continue
        profiles = meta.get('offered_qos_profiles')
        if isinstance(profiles, str):
            try:
                profiles = yaml.safe_load(profiles)
            except yaml.YAMLError:
                return None
        return len(profiles) if isinstance(profiles, list) else None
    return None


def report(result: Identification, bag: Path, topics: dict[str, Any],
           warnings: Sequence[str]) -> str:
    """Return the whole printed report."""
    lines = [f'bag: {bag}', f'commands: {topics.get("cmd")}, odometry: {topics.get("odom")}, '
             f'fit over {_seconds(result.duration)}, grid {_seconds(result.grid_step)}']
    axis_warnings = {fit.warning for fit in result.axes}
    lines += [f'warning: {w}' for w in warnings if w not in axis_warnings]
    lines += [format_axis(fit) for fit in result.axes]
    if math.isfinite(result.delay):
        lines.append(f'shared dead time {_seconds(result.delay)}  95 % '
                     f'{_interval(result.delay_interval)}')
    fragment = params_fragment(result)
    if fragment:
        lines += ['', '# params file fragment for the controller node', fragment]
    return '\n'.join(lines)


def _json_ready(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    return value


def result_document(result: Identification) -> dict[str, Any]:
    """Return the result as a JSON-ready document (NaN as null)."""
    doc = dataclasses.asdict(result)
    doc['identified'] = result.identified
    return _json_ready(doc)


def run(args: argparse.Namespace) -> int:
    """Identify the bag of ``args``, print the report; return the exit code."""
    try:
        settings = IdentifySettings(max_delay=args.max_delay,
                                    max_time_constant=args.max_time_constant,
                                    cmd_timeout=args.cmd_timeout)
        data = load_bag(args.bag, odom_topic=args.odom_topic, cmd_topic=args.cmd_topic,
                        require=('odom', 'cmd'))
    except (BagError, OSError, ValueError) as exc:
        print(f'identify: {exc}', file=sys.stderr)
        return EXIT_ERROR
    t0 = float(data.odom_t[0])
    window = (None if args.start is None else t0 + args.start,
              None if args.end is None else t0 + args.end)
    result = identify(data.cmd_t, data.cmd, data.odom_t, data.twists, settings,
                      twist_covariance=data.twist_cov, window=window)
    warnings = [*data.warnings, *result.warnings]
    publishers = command_publishers(args.bag, data.topics.get('cmd'))
    if publishers is not None and publishers > 1:
        warnings.insert(0, f'the bag lists {publishers} publishers on {data.topics.get("cmd")} '
                        'when it was recorded: something besides excite commanded the base (a '
                        'controller left running?)')
    print(report(result, args.bag, data.topics, warnings))
    if args.json is not None:
        doc = result_document(result)
        doc['bag'] = str(args.bag)
        doc['topics'] = data.topics
        args.json.write_text(json.dumps(doc, indent=2) + '\n')
    if not result.identified:
        print('identify: the run cannot tell ' + ' and '.join(
            f'the {f.axis} axis ({f.reason})' for f in result.axes if not f.identified),
            file=sys.stderr)
        return EXIT_CANNOT_TELL
    return EXIT_OK


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line."""
    return run(build_parser().parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())

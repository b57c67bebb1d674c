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
``analyze BAG``: tracking metrics and plots of a rosbag2 MCAP bag with odometry and a path.

BAG is a bag directory (``metadata.yaml`` + ``*.mcap``) or a single ``.mcap`` file, ours or
not. Messages are read with ``mpc_follower.bagio.reader`` (so a bag whose recorder was
killed, with no summary or footer, is read as far as it goes, with a warning). How topics
are found and every time is put on the odometry stamps' clock: ``analysis.load``; time zero
and the tracked window (it ends at the goal): ``analysis.metrics``.

Metrics (``metrics.json`` in ``--output``, default the bag's folder, and a table on stdout):
cross-track error RMS / max (overall and after convergence), heading error RMS, time to
converge, goal reached and time to goal, command rate and jitter (std and p99 of the
intervals, over the commands sent while tracking), solve time p50 / p99 (the
diagnostics' ``solve_time``), and commands beyond the controller's bounds
(``--max-linear-vel`` etc., else the diagnostics' keys of the same names when the controller
publishes them); the minimum clearance to the obstacles (the sim's markers, else the scans),
the time blocked and the sim's contacts (``analysis.clearance``). Plots (PNG,
``analysis.plots``): the path with the driven trajectory, robot poses and the obstacles (or
the scans' points), the tracking errors over time, v and w against their bounds, and the
solve-time histogram.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
from pathlib import Path
import sys
from typing import Any, Mapping, Optional, Sequence

from mpc_follower.tools.analysis.load import BagData, BagError, load_bag
from mpc_follower.tools.analysis.metrics import (BOUND_KEYS, compute_metrics, json_ready,
                                                 Tracking)
from mpc_follower.tools.analysis.plots import PLOT_FILES, write_plots
from mpc_follower.tools.analysis.table import format_table

# The public names (demo and the tests use analyze_bag, report, BagError and the constants).
__all__ = ['Analysis', 'analyze_bag', 'BagError', 'BOUND_KEYS', 'build_parser', 'main',
           'PLOT_FILES', 'report', 'run']


@dataclass(frozen=True)
class Analysis:
    """Result of ``analyze_bag``: the metrics document and the files written."""

    metrics: dict[str, Any]
    json_path: Optional[Path]
    plots: tuple[Path, ...]
    warnings: tuple[str, ...]
    data: BagData
    tracking: Tracking


def analyze_bag(bag: Path, output: Optional[Path] = None, plots: bool = True,
                json_path: Optional[Path] = None, odom_topic: Optional[str] = None,
                path_topic: Optional[str] = None, cmd_topic: Optional[str] = None,
                diagnostics_topic: Optional[str] = None,
                bounds: Mapping[str, Optional[float]] | None = None,
                convergence_threshold: float = 0.05, convergence_hold: float = 2.0,
                goal_tolerance: float = 0.1, obstacles_topic: Optional[str] = None,
                scan_topic: Optional[str] = None,
                robot_radius: Optional[float] = None) -> Analysis:
    """
    Analyze a bag: write its metrics and plots, and return them.

    The metrics go to ``json_path`` (default ``<output>/metrics.json``) and, with ``plots``,
    the PNG figures into ``output`` (default: the bag's folder). ``bounds`` override the
    diagnostics' (m/s, rad/s; keys ``BOUND_KEYS``), ``convergence_threshold`` (m),
    ``convergence_hold`` (s) and ``goal_tolerance`` (m) set what counts as converged and
    as the goal; ``obstacles_topic`` and ``scan_topic`` as the other topics, ``robot_radius``
    (m) overrides the controller's diagnostics for the clearance.

    Raises BagError when the bag cannot be analyzed.
    """
    bag = Path(bag)
    data = load_bag(bag, odom_topic, path_topic, cmd_topic, diagnostics_topic,
                    obstacles_topic=obstacles_topic, scan_topic=scan_topic)
    document, track = compute_metrics(data, bounds, convergence_threshold, convergence_hold,
                                      goal_tolerance, robot_radius)
    out = Path(output) if output is not None else (bag if bag.is_dir() else bag.parent)
    out.mkdir(parents=True, exist_ok=True)
    written: tuple[Path, ...] = ()
    if plots:
        written = write_plots(data, track, document, out)
        document['plots'] = [str(p) for p in written]
    target = Path(json_path) if json_path is not None else out / 'metrics.json'
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(json_ready(document), indent=2, allow_nan=False) + '\n',
                      encoding='utf-8')
    return Analysis(metrics=document, json_path=target, plots=written,
                    warnings=data.warnings, data=data, tracking=track)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``analyze``."""
    parser = argparse.ArgumentParser(
        prog='analyze', description='Tracking metrics and plots of a rosbag2 MCAP bag.')
    parser.add_argument('bag', type=Path, help='bag directory (metadata.yaml + .mcap) or a '
                        '.mcap file')
    parser.add_argument('--odom-topic', help='odometry topic (default: by type)')
    parser.add_argument('--path-topic', help='reference path topic (default: by type)')
    parser.add_argument('--cmd-topic', help='velocity command topic (default: by type)')
    parser.add_argument('--diagnostics-topic', help='diagnostics topic (default: by type)')
    parser.add_argument('--obstacles-topic', help="the sim's obstacle markers (default: a "
                        'MarkerArray topic named obstacles)')
    parser.add_argument('--scan-topic', help='laser scan topic (default: by type)')
    parser.add_argument('--robot-radius', type=float, help='robot radius for the clearance '
                        "[m] (default: the controller's diagnostics, else 0.2)")
    parser.add_argument('--output', type=Path, help='folder for metrics.json and the plots '
                        '(default: the bag folder)')
    parser.add_argument('--no-plots', action='store_true', help='write no PNG figures')
    parser.add_argument('--json', type=Path, help='metrics file (default: OUTPUT/metrics.json)')
    parser.add_argument('--max-linear-vel', type=float, help='controller bound on v [m/s]')
    parser.add_argument('--min-linear-vel', type=float, help='controller lower bound on v '
                        '[m/s] (negative when reversing is allowed)')
    parser.add_argument('--max-angular-vel', type=float, help='controller bound on |w| '
                        '[rad/s]')
    parser.add_argument('--convergence-threshold', type=float, default=0.05,
                        help='cross-track error below which the robot is on the path [m] '
                        '(default 0.05)')
    parser.add_argument('--convergence-hold', type=float, default=2.0,
                        help='for how long it must stay below it [s] (default 2)')
    parser.add_argument('--goal-tolerance', type=float, default=0.1,
                        help='distance to the path end that counts as the goal [m] '
                        '(default 0.1)')
    return parser


def run(args: argparse.Namespace) -> Analysis:
    """Run ``analyze_bag`` with parsed command-line arguments."""
    return analyze_bag(
        args.bag, output=args.output, plots=not args.no_plots, json_path=args.json,
        odom_topic=args.odom_topic, path_topic=args.path_topic, cmd_topic=args.cmd_topic,
        diagnostics_topic=args.diagnostics_topic,
        bounds={'max_linear_vel': args.max_linear_vel, 'min_linear_vel': args.min_linear_vel,
                'max_angular_vel': args.max_angular_vel},
        convergence_threshold=args.convergence_threshold,
        convergence_hold=args.convergence_hold, goal_tolerance=args.goal_tolerance,
        obstacles_topic=args.obstacles_topic, scan_topic=args.scan_topic,
        robot_radius=args.robot_radius)


def report(analysis: Analysis) -> str:
    """Return the text printed after an analysis: the bag, the table, the files written."""
    lines = [f'bag: {analysis.metrics["bag"]}']
    lines.append(format_table(analysis.metrics))
    lines.append(f'metrics: {analysis.json_path}')
    lines.extend(f'plot: {p}' for p in analysis.plots)
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Analyze a bag from the command line; return 0, or 1 if it cannot be analyzed."""
    args = build_parser().parse_args(argv)
    try:
        analysis = run(args)
    except (BagError, OSError, ValueError) as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 1
    for warning in analysis.warnings:
        print(f'analyze: warning: {warning}', file=sys.stderr)
    print(report(analysis))
    return 0


if __name__ == '__main__':
    sys.exit(main())

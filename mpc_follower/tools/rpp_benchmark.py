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
Nav2 RPP's latency benchmark, ported: RPP's README figures, their reproduction, and ours.

``python -m mpc_follower.tools.rpp_benchmark`` runs the benchmark's grid (``--full``: its full
one) with the re-implemented RPP (``tools.rpp_baseline``) in the ported harness
(``core.latency_benchmark``) and prints it as upstream does, then the README's figures beside
the reproduction and this project's ``PathFollower`` (told the dead time and lags, and told
nothing). All on sim time; figures in cm and degrees. See docs/rpp_benchmark.md.
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass, replace
import math
from pathlib import Path
from typing import Sequence

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.drivetrain_monitor import MonitoredDriveTrain
from mpc_follower.core.follower import PathFollower
from mpc_follower.core.latency_benchmark import (BenchmarkScenario, LEGGED, plant, PlantModel,
                                                 plants, run, RunResult, scenarios, SEED, Tick)
from mpc_follower.tools.rpp_baseline import (BASELINE, BASELINE_TIGHT, COMP,
                                             COMP_DELAY_ERROR, COMP_LEAD, COMP_TIGHT, PREDICT,
                                             RegulatedPurePursuit, rpp_params, RppVariant,
                                             VARIANTS)

#: The final-turn overshoot case of the README: 0.4 s dead time + 0.4 s lag on both axes.
OVERSHOOT_PLANT = plant('d0.40_tau0.40', 0.4, 0.4)

#: The README's figures (004c74d0): RMS cross-track (cm) on the legged robot, baseline at
#: lookahead 0.6 m and compensated at 0.3 m; final-turn overshoot (deg) at 0.4 s + 0.4 s.
README = {
    ('swath', 'rms', 'uncompensated'): 4.0, ('swath', 'rms', 'compensated'): 0.5,
    ('s_curve', 'rms', 'uncompensated'): 5.9, ('s_curve', 'rms', 'compensated'): 0.9,
    ('swath', 'overshoot', 'uncompensated'): 24.0, ('swath', 'overshoot', 'compensated'): 0.1,
}


def project_config(plant_model: PlantModel | None = None,
                   drive_train: bool = False) -> MpcConfig:
    """
    Return this project's controller with the issue's settings, told ``plant_model`` or not.

    desired_linear_vel 0.5, max_angular_vel 2.5, max_angular_accel 3.2, tolerances 0.25 m and
    0.25 rad, the rest default (the drive-train monitor applied); told: ``input_delay`` (the
    angular dead time, the one this model has for both axes) and the two lags, the monitor's
    estimate not applied; with ``drive_train`` also the per-axis dead times, the gains and the
    deadbands.
    """
    cfg = MpcConfig(desired_linear_vel=0.5, max_angular_vel=2.5, max_angular_accel=3.2,
                    xy_goal_tolerance=0.25, yaw_goal_tolerance=0.25)
    if plant_model is None:
        return cfg
    cfg = replace(cfg, apply_drive_train_estimate=False,
                  input_delay=plant_model.angular_delay,
                  linear_time_constant=plant_model.linear_time_constant,
                  angular_time_constant=plant_model.angular_time_constant)
    if not drive_train:
        return cfg
    return replace(cfg, linear_delay=plant_model.linear_delay,
                   angular_delay=plant_model.angular_delay,
                   linear_gain=plant_model.linear_gain, angular_gain=plant_model.angular_gain,
                   linear_deadband=plant_model.linear_deadband,
                   angular_deadband=plant_model.angular_deadband)


class FollowerController:
    """
    This project's ``PathFollower`` in the benchmark's loop, on its clock, as the node runs it.

    The drive-train monitor (``core.drivetrain_monitor``) takes every tick, and its estimate
    is applied where ``cfg.apply_drive_train_estimate`` is (the default), as in the node.
    """

    def __init__(self, cfg: MpcConfig, name: str) -> None:
        """Take the configuration; ``name`` labels the row."""
        self.cfg = cfg
        self.name = name
        self._follower = PathFollower(cfg)
        self.monitor = MonitoredDriveTrain(cfg)

    def reset(self, scenario: BenchmarkScenario) -> None:
        """Start over on ``scenario``'s plan, its goal heading the last pose's."""
        self._follower = PathFollower(self.cfg)
        self.monitor = MonitoredDriveTrain(self.cfg)
        self._follower.set_path(scenario.plan[:, :2], goal_yaw=float(scenario.goal[2]))

    def compute(self, tick: Tick) -> tuple[float, float]:
        """Return the follower's command for the measured pose and twist at ``tick.t``."""
        cmd = self._follower.compute(tick.pose, twist=tick.twist, stamp=tick.t, now=tick.t)
        self.monitor.step(self._follower, tick.t, cmd.u, tick.twist, tick.t)
        return float(cmd.u[0]), float(cmd.u[1])


def rpp(plant_model: PlantModel, variant: RppVariant) -> RegulatedPurePursuit:
    """Return RPP as the benchmark configures ``variant`` on ``plant_model``."""
    return RegulatedPurePursuit(rpp_params(plant_model, variant), variant.name)


@dataclass(frozen=True)
class Row:
    """One run of the table."""

    path: str
    plant: str
    controller: str
    result: RunResult


def run_grid(full: bool = False, csv_dir: Path | None = None, seed: int = SEED,
             upstream_plant: bool = False) -> list[Row]:
    """Run RPP's rows on every scenario and plant of the benchmark (its order)."""
    variants = VARIANTS + ((COMP_LEAD,) if full else ())
    rows = []
    for scenario in scenarios():
        for p in plants(full):
            for v in variants:
                rows.append(Row(scenario.name, p.name, v.name,
                                run(scenario, p, rpp(p, v), seed, upstream_plant)))
                _csv(csv_dir, rows[-1])
    return rows


def run_project(csv_dir: Path | None = None, seed: int = SEED,
                upstream_plant: bool = False) -> list[Row]:
    """
    Run this project on the legged plant and the overshoot case (told).

    On the legged plant: told, told nothing (the defaults: the monitor applied) and told
    nothing with the monitor off (``apply_drive_train_estimate`` false, the legacy set).
    """
    rows = []
    cases = [(LEGGED, 'told delay + lags', project_config(LEGGED)),
             (LEGGED, TOLD_ALL, project_config(LEGGED, drive_train=True)),
             (LEGGED, 'told nothing', project_config()),
             (LEGGED, 'monitor off', replace(project_config(), apply_drive_train_estimate=False)),
             (OVERSHOOT_PLANT, 'told delay + lags', project_config(OVERSHOOT_PLANT))]
    by_name = {s.name: s for s in scenarios()}
    for p, label, cfg in cases:
        names = ('swath', 's_curve') if p is LEGGED else ('swath',)
        for name in names:
            result = run(by_name[name], p, FollowerController(cfg, label), seed,
                         upstream_plant)
            rows.append(Row(name, p.name, label, result))
            _csv(csv_dir, rows[-1])
    return rows


#: The row told the whole drive train: per-axis dead time, lags, gains and deadbands.
TOLD_ALL = 'told delay + lags + gain + deadband'


def _csv(csv_dir: Path | None, row: Row) -> None:
    if csv_dir is None:
        return
    csv_dir.mkdir(parents=True, exist_ok=True)
    name = f'{row.path}__{row.plant}__{row.controller}.csv'.replace(' ', '_').replace('+', 'p')
    with open(csv_dir / name, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t', 'x', 'y', 'yaw', 'v', 'w', 'cmd_v', 'cmd_w', 'cte'])
        w.writerows(row.result.trace.tolist())


def grid_table(rows: Sequence[Row]) -> str:
    """Return the rows as the upstream benchmark prints them (m, s, rad)."""
    head = (f'{"path":<8} {"plant":<14} {"controller":<17} {"ok":>4} {"rms_cte":>8} '
            f'{"max_cte":>8} {"time":>7} {"xy_err":>7} {"yaw_err":>7} {"start_os":>8} '
            f'{"goal_os":>8} {"rev":>4}')
    lines = [head]
    for r in rows:
        x = r.result
        lines.append(
            f'{r.path:<8} {r.plant:<14} {r.controller:<17} {"yes" if x.success else "NO":>4} '
            f'{x.rms_cte:8.3f} {x.max_cte:8.3f} {x.time:7.1f} {x.final_xy_error:7.3f} '
            f'{x.final_yaw_error:7.3f} {x.start_overshoot:8.3f} {x.goal_overshoot:8.3f} '
            f'{x.goal_rotation_reversals:4d}')
    return '\n'.join(lines)


def _find(rows: Sequence[Row], path: str, plant_name: str, controller: str) -> RunResult:
    return next(r.result for r in rows
                if (r.path, r.plant, r.controller) == (path, plant_name, controller))


def _cm(result: RunResult) -> str:
    text = f'{100.0 * result.rms_cte:.2f} cm'
    return text if result.success else text + ', never finishes'


def _deg(result: RunResult) -> str:
    return f'{math.degrees(result.goal_overshoot):.2f} deg'


def summary_table(rpp_rows: Sequence[Row], project_rows: Sequence[Row]) -> str:
    """Return the README's figures, their reproduction and this project's, as markdown."""
    def readme(path: str, what: str, which: str) -> str:
        value = README[(path, what, which)]
        return f'{value:g} cm' if what == 'rms' else f'{value:g} deg'

    lines = ['| | RPP uncompensated (README / here) | RPP compensated (README / here) '
             '| this project, told delay + lags | this project, told delay + lags + gain + '
             'deadband | this project, told nothing (defaults: the monitor applied) '
             '| this project, told nothing, monitor off |',
             '|---|---|---|---|---|---|---|']
    for path, label in (('swath', 'swath RMS'), ('s_curve', 'S-curve RMS')):
        base = _find(rpp_rows, path, LEGGED.name, BASELINE.name)
        comp = _find(rpp_rows, path, LEGGED.name, COMP_TIGHT.name)
        told = _find(project_rows, path, LEGGED.name, 'told delay + lags')
        blind = _find(project_rows, path, LEGGED.name, 'told nothing')
        off = _find(project_rows, path, LEGGED.name, 'monitor off')
        told_all = _find(project_rows, path, LEGGED.name, TOLD_ALL)
        lines.append(f'| {label} | {readme(path, "rms", "uncompensated")} / {_cm(base)} '
                     f'| {readme(path, "rms", "compensated")} / {_cm(comp)} '
                     f'| {_cm(told)} | {_cm(told_all)} | {_cm(blind)} | {_cm(off)} |')
    base = _find(rpp_rows, 'swath', OVERSHOOT_PLANT.name, BASELINE.name)
    comp = _find(rpp_rows, 'swath', OVERSHOOT_PLANT.name, COMP.name)
    told = _find(project_rows, 'swath', OVERSHOOT_PLANT.name, 'told delay + lags')
    lines.append(f'| final-turn overshoot (0.4 s + 0.4 s) '
                 f'| {readme("swath", "overshoot", "uncompensated")} / {_deg(base)} '
                 f'| {readme("swath", "overshoot", "compensated")} / {_deg(comp)} '
                 f'| {_deg(told)} | - | - | - |')
    return '\n'.join(lines)


def reproduction(rpp_rows: Sequence[Row]) -> list[tuple[str, float, float]]:
    """Return (figure, README value, reproduced value) of the README's six figures."""
    pairs = [('swath rms uncompensated (cm)', 'swath', LEGGED, BASELINE, 'rms'),
             ('swath rms compensated (cm)', 'swath', LEGGED, COMP_TIGHT, 'rms'),
             ('s_curve rms uncompensated (cm)', 's_curve', LEGGED, BASELINE, 'rms'),
             ('s_curve rms compensated (cm)', 's_curve', LEGGED, COMP_TIGHT, 'rms'),
             ('swath overshoot uncompensated (deg)', 'swath', OVERSHOOT_PLANT, BASELINE,
              'overshoot'),
             ('swath overshoot compensated (deg)', 'swath', OVERSHOOT_PLANT, COMP,
              'overshoot')]
    out = []
    for label, path, p, v, what in pairs:
        r = _find(rpp_rows, path, p.name, v.name)
        value = 100.0 * r.rms_cte if what == 'rms' else math.degrees(r.goal_overshoot)
        which = 'uncompensated' if v is BASELINE else 'compensated'
        out.append((label, README[(path, what, which)], value))
    return out


def upstream_checks(rows: Sequence[Row], full: bool = False) -> list[tuple[str, bool]]:
    """
    Return the upstream benchmark's own assertions on RPP's rows, each (what, holds).

    On the ideal plant compensation changes nothing; on plants with a dead time of 0.25 s or
    more and a lag of 0.2 s or more, every compensated row finishes, the final turn's
    overshoot is at most max(0.02 rad, half the baseline's), and the compensated rows at 0.3 m
    and (delay 30 % short) at 0.45 m beat half and 0.8 of the better baseline.
    """
    out = []
    for scenario in scenarios():
        for p in plants(full):
            def r(variant: RppVariant) -> RunResult:
                return _find(rows, scenario.name, p.name, variant.name)
            base, predict, comp, base_tight = r(BASELINE), r(PREDICT), r(COMP), r(BASELINE_TIGHT)
            comp_tight, delay_error = r(COMP_TIGHT), r(COMP_DELAY_ERROR)
            at = f'{scenario.name} {p.name}'
            if p.is_identity:
                out.append((f'{at}: baseline finishes', base.success))
                out.append((f'{at}: compensation changes nothing',
                            abs(predict.rms_cte - base.rms_cte) <= 1e-9
                            and abs(comp.rms_cte - base.rms_cte) <= 1e-9
                            and abs(comp_tight.rms_cte - base_tight.rms_cte) <= 1e-9))
                continue
            if p.linear_delay < 0.25 or p.linear_time_constant < 0.2:
                continue
            out.append((f'{at}: every compensated row finishes',
                        all(x.success for x in (predict, comp, comp_tight, delay_error))))
            if scenario.rotate_at_goal:
                out.append((f'{at}: final turn overshoot {comp.goal_overshoot:.3f} rad <= '
                            f'max(0.02, 0.5 x {base.goal_overshoot:.3f})',
                            comp.goal_overshoot <= max(0.02, 0.5 * base.goal_overshoot)))
            best = min(base.rms_cte, base_tight.rms_cte)
            out.append((f'{at}: comp_L0.3 {comp_tight.rms_cte:.4f} < 0.5 x best baseline '
                        f'{best:.4f}', comp_tight.rms_cte < 0.5 * best))
            out.append((f'{at}: comp_L0.45_d-30% {delay_error.rms_cte:.4f} < 0.8 x best '
                        f'baseline {best:.4f}', delay_error.rms_cte < 0.8 * best))
    return out


def main(args: Sequence[str] | None = None) -> int:
    """Run the benchmark; print upstream's table, then the README's figures beside ours."""
    parser = argparse.ArgumentParser(prog='rpp_benchmark',
                                     description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--full', action='store_true',
                        help="the benchmark's full plant grid and the lead compensation row")
    parser.add_argument('--csv-dir', type=Path, default=None,
                        help='write each run as CSV (t, x, y, yaw, v, w, cmd_v, cmd_w, cte)')
    parser.add_argument('--seed', type=int, default=SEED,
                        help="seed of the plant noise (default %(default)s, the benchmark's)")
    parser.add_argument('--upstream-plant', action='store_true',
                        help="integrate the plant as upstream does (a cross-check of core.sim's)")
    opts = parser.parse_args(args)
    rpp_rows = run_grid(opts.full, opts.csv_dir, opts.seed, opts.upstream_plant)
    print(grid_table(rpp_rows))
    print()
    checks = upstream_checks(rpp_rows, opts.full)
    for what, holds in checks:
        print(f'{"PASS" if holds else "FAIL"}: {what}')
    project_rows = run_project(opts.csv_dir, opts.seed, opts.upstream_plant)
    print()
    print(grid_table(project_rows))
    print()
    print(summary_table(rpp_rows, project_rows))
    print()
    for label, readme, value in reproduction(rpp_rows):
        off = abs(value - readme) / readme if readme else math.inf
        print(f'{label:<38} README {readme:5.1f}  here {value:6.2f}  ({100 * off:4.0f} % off)')
    return 0 if all(holds for _, holds in checks) else 1


if __name__ == '__main__':
    raise SystemExit(main())

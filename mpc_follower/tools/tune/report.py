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
What ``tune`` writes and prints: the params-file fragments, the table, the progress line.

* ``best.yaml``: the tuned values in this node's layout (``mpc_follower: ros__parameters:``),
  to give the ``controller`` with ``--params-file`` after the robot's own file;
* ``best_nav2.yaml``: the same under Nav2's ``controller_server: ros__parameters:
  FollowPath:`` (the plugin's name is ``--nav2-name``);
* ``table.md``: the defaults against the tuned values on every path, side by side (printed);
* ``result.json``: the best trial, both configurations' figures per path, the study's counts.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import time
from typing import Any, Mapping, Optional

import yaml

from mpc_follower.core.config import MpcConfig
from mpc_follower.tools.tune.objective import Evaluation, PathScore
from mpc_follower.tools.tune.space import SearchSpace

NODE_NAME = 'mpc_follower'


def _round(value: float) -> float:
    return float(f'{value:.4g}')


def tuned_values(cfg: MpcConfig, space: SearchSpace) -> dict[str, Any]:
    """Return the controller parameters the space sets, as the params file writes them."""
    names = {d.name for d in space.dimensions} | set(space.fixed)
    out: dict[str, Any] = {}
    if names & {'state_weights.xy', 'state_weights.yaw'}:
        out['state_weights'] = [_round(w) for w in cfg.state_weights]
    if names & {'input_weights.v', 'input_weights.w'}:
        out['input_weights'] = [_round(w) for w in cfg.input_weights]
    if 'terminal_weight' in names:
        out['terminal_weight'] = _round(cfg.terminal_weight)
    if 'horizon' in names:
        out['horizon'] = int(cfg.horizon)
    if 'desired_linear_vel' in names:
        out['desired_linear_vel'] = _round(cfg.desired_linear_vel)
    return out


def node_fragment(values: Mapping[str, Any]) -> str:
    """Return the fragment in this node's layout."""
    return yaml.safe_dump({NODE_NAME: {'ros__parameters': dict(values)}},
                          default_flow_style=None, sort_keys=False)


def nav2_fragment(values: Mapping[str, Any], plugin: str = 'FollowPath') -> str:
    """Return the fragment in Nav2's layout (controller_server, the plugin's name)."""
    return yaml.safe_dump({'controller_server': {'ros__parameters': {plugin: dict(values)}}},
                          default_flow_style=None, sort_keys=False)


def _mm(value: float) -> str:
    return f'{1000.0 * value:.1f}'


def table(defaults: Evaluation, tuned: Evaluation, check: frozenset[str] = frozenset()) -> str:
    """Return the markdown table: per path, defaults | tuned figures (means over plants)."""
    head = ('| path | score | cross-track RMS mm | worst max mm | goal mm | time to goal s '
            '| jitter rad/s² | jerk m/s³ | goal reached |')
    lines = [head, '|' + '---|' * 9]

    def row(name: str, d: PathScore, t: PathScore) -> str:
        def pair(fmt: Any, get: Any) -> str:
            return f'{fmt(get(d))} / {fmt(get(t))}'
        n = len(d.runs)
        return (f'| {name} | {pair(lambda v: f"{v:.3f}", lambda p: p.score)} '
                f'| {pair(_mm, lambda p: p.mean("cross_track_rms"))} '
                f'| {pair(_mm, lambda p: p.worst("cross_track_max"))} '
                f'| {pair(_mm, lambda p: p.mean("goal_position"))} '
                f'| {pair(lambda v: f"{v:.1f}", lambda p: p.mean("time_to_goal"))} '
                f'| {pair(lambda v: f"{v:.3f}", lambda p: p.mean("jitter"))} '
                f'| {pair(lambda v: f"{v:.2f}", lambda p: p.mean("jerk"))} '
                f'| {d.reached}/{n} / {t.reached}/{n} |')
    for d, t in zip(defaults.paths, tuned.paths):
        lines.append(row(d.path + (' (not tuned on)' if d.path in check else ''), d, t))
    lines.append('')
    lines.append('Each cell: defaults / tuned. Means over the plants; "worst max" is the '
                 'largest over them.')
    return '\n'.join(lines)


def progress_line(study: Any, budget: Optional[int], started: float, first: int) -> str:
    """Return one line: trials done, running, failed, the best so far, the rate."""
    from optuna.trial import TrialState
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    running = sum(t.state == TrialState.RUNNING for t in trials)
    failed = sum(t.state == TrialState.FAIL for t in trials)
    line = f'[tune] {len(complete)}' + (f'/{budget}' if budget else '') + ' trials'
    line += f' ({running} running, {failed} failed)'
    if complete:
        best = min(complete, key=lambda t: t.value)
        line += f', best {best.value:.4g} (#{best.number})'
        defaults = [t for t in complete if t.user_attrs.get('defaults')]
        if defaults:
            line += f', defaults {defaults[0].value:.4g}'
    minutes = (time.time() - started) / 60.0
    new = sum(1 for t in complete if t.number >= first)
    if minutes > 0.0 and new:
        line += f', {new / minutes:.1f} trials/min'
    return line


def result_document(study: Any, best: Any, values: Mapping[str, Any], defaults: Evaluation,
                    tuned: Evaluation) -> dict[str, Any]:
    """Return the JSON document of the result."""
    from optuna.trial import TrialState
    counts = {s.name.lower(): sum(t.state == s for t in study.trials) for s in TrialState}

    def figures(ev: Evaluation) -> dict[str, Any]:
        return {'score': ev.score, 'summary': ev.summary(),
                'paths': {p.path: {'score': p.score, 'runs': [r.__dict__ for r in p.runs]}
                          for p in ev.paths}}

    doc = {'study': study.study_name, 'trials': counts,
           'best_trial': {'number': best.number, 'value': best.value, 'params': best.params},
           'tuned': dict(values), 'defaults_figures': figures(defaults),
           'tuned_figures': figures(tuned)}
    return _finite(doc)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def write_outputs(out: Path, values: Mapping[str, Any], plugin: str, text_table: str,
                  doc: Mapping[str, Any]) -> dict[str, Path]:
    """Write the fragments, the table and the JSON; return their paths by kind."""
    out.mkdir(parents=True, exist_ok=True)
    files = {'node': out / 'best.yaml', 'nav2': out / 'best_nav2.yaml',
             'table': out / 'table.md', 'json': out / 'result.json'}
    files['node'].write_text(node_fragment(values))
    files['nav2'].write_text(nav2_fragment(values, plugin))
    files['table'].write_text(text_table + '\n')
    files['json'].write_text(json.dumps(doc, indent=2) + '\n')
    return files

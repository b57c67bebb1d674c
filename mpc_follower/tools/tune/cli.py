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
``tune``: search the controller's weights and horizon on the robot's own drive train.

Each trial runs the controller, in-process on sim time, on every path against several
plants drawn within the drive train's 95 % intervals, and scores the runs (tracking, goal,
time, smoothness, solver work). Optuna's TPE searches the space; the study lives in an
SQLite file under the output directory (resumable: run the same command again) or in any
database URL that many machines share. See docs/tuning.md.

Exit codes: 0 done; 1 bad input or no trial finished; 2 usage, or Optuna is not installed;
130 interrupted (the finished trials are kept, and the outputs written from them).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time
from typing import Any, Optional, Sequence

import numpy as np

from mpc_follower.tools.tune.inputs import InputError, load_params_file
from mpc_follower.tools.tune.objective import DEFAULT_WEIGHTS, Objective, parse_weight, \
    run_path
from mpc_follower.tools.tune.plant import plant_spec, sample_plants
from mpc_follower.tools.tune.report import (progress_line, result_document, table,
                                            tuned_values, write_outputs)
from mpc_follower.tools.tune.sources import bag_paths, load_path
from mpc_follower.tools.tune.space import apply, load_space

DEFAULT_PATHS = ('figure_eight', 'square')
DEFAULT_TRIALS = 50
EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    p = argparse.ArgumentParser(
        prog='tune', description=__doc__.split('\n\n')[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Optuna is an optional extra: pip install 'mpc_follower[tune]'. "
               'Exit codes: 0 done, 1 error, 2 usage or no Optuna, 130 interrupted.')
    g = p.add_argument_group('the robot')
    g.add_argument('--params-file', type=Path,
                   help="the controller's params file (limits, drive train told; e.g. what "
                        '`identify` printed); default: the defaults')
    g.add_argument('--plant', type=Path,
                   help='YAML of the plant: NAME: VALUE or NAME: {value: V, interval: [LO, '
                        'HI]} per core.sim.SimParams field (default: the drive train of the '
                        'params file)')
    g.add_argument('--plant-value', action='append', default=[], metavar='NAME=V[,LO,HI]',
                   help='one plant field, with its 95 %% interval to vary it (repeatable)')
    g.add_argument('--plants', type=int, default=3,
                   help='plants per trial: the nominal one and a Latin hypercube over the '
                        'intervals (default %(default)s)')
    g = p.add_argument_group('the paths')
    g.add_argument('--path', action='append', default=[], metavar='SPEC',
                   help="a shape (figure_eight, 'sine:{length: 4.0}', ...) or a .csv/.yaml "
                        f'path file (repeatable; default: {", ".join(DEFAULT_PATHS)})')
    g.add_argument('--bag', action='append', default=[], type=Path,
                   help='a recorded bag: every distinct path of its path topic (repeatable)')
    g.add_argument('--bag-topic', help='the path topic of --bag (default: path)')
    g.add_argument('--check-path', action='append', default=[], metavar='SPEC',
                   help='a path to compare on that is not tuned on (repeatable)')
    g = p.add_argument_group('the search')
    g.add_argument('--space', type=Path, help='YAML narrowing or widening the search space')
    g.add_argument('--weight', action='append', default=[], metavar='NAME=W',
                   help="a score term's weight (repeatable; "
                        + ', '.join(f'{k} {v:g}' for k, v in DEFAULT_WEIGHTS.items()) + ')')
    g.add_argument('--trials', type=int,
                   help=f"the study's total of trials, shared by every worker (default "
                        f'{DEFAULT_TRIALS} unless --minutes is given)')
    g.add_argument('--minutes', type=float, help='start no trial after this many minutes')
    g.add_argument('--workers', type=int, default=1,
                   help='local worker processes (default %(default)s)')
    g.add_argument('--seed', type=int, default=0,
                   help='seed of the plants and the sampler (default %(default)s)')
    g = p.add_argument_group('the study')
    g.add_argument('--output', type=Path, default=Path('tune_results'),
                   help='output directory (default %(default)s)')
    g.add_argument('--storage',
                   help='Optuna RDB URL, e.g. postgresql://user:pw@host/db (default: '
                        'sqlite:///OUTPUT/study.db)')
    g.add_argument('--study', default='tune', help='study name (default %(default)s)')
    g.add_argument('--heartbeat', type=int, default=10,
                   help='s between trial heartbeats; a trial silent for twice that is '
                        'failed and retried (default %(default)s)')
    g.add_argument('--nav2-name', default='FollowPath',
                   help="the controller plugin's name in Nav2's fragment (default "
                        '%(default)s)')
    g.add_argument('--no-plots', action='store_true', help='write no figures')
    return p


def _problem(args: argparse.Namespace) -> Any:
    from mpc_follower.tools.tune.study import Problem
    params = load_params_file(args.params_file)
    paths = [load_path(s) for s in (args.path or ([] if args.bag else DEFAULT_PATHS))]
    for bag in args.bag:
        paths += bag_paths(bag, args.bag_topic)
    names = [p.name for p in paths]
    if len(set(names)) != len(names):
        raise InputError(f'a path is given twice: {names}')
    spec = plant_spec(params.parameters, args.plant, args.plant_value)
    plants = sample_plants(spec, args.plants, args.seed)
    space = load_space(args.space, params.config)
    weights = dict(DEFAULT_WEIGHTS)
    weights.update(parse_weight(w) for w in args.weight)
    objective = Objective(params.config, tuple(paths), plants, weights)
    out = args.output.resolve()
    storage = args.storage or f'sqlite:///{out / "study.db"}'
    trials = args.trials if args.trials is not None else \
        (None if args.minutes is not None else DEFAULT_TRIALS)
    deadline = None if args.minutes is None else time.time() + 60.0 * args.minutes
    problem = Problem(objective, space, storage, args.study, trials, deadline, args.seed,
                      args.heartbeat)
    checks = tuple(load_path(s) for s in args.check_path)
    return problem, spec, checks, params


class Progress:
    """Print the progress line as trials finish (in place on a terminal)."""

    def __init__(self, budget: Optional[int], first: int) -> None:
        self.budget, self.first, self.started = budget, first, time.time()
        self.tty = sys.stderr.isatty()

    def __call__(self, study: Any) -> None:
        line = progress_line(study, self.budget, self.started, self.first)
        print(('\r' + line + '\033[K') if self.tty else line, end='' if self.tty else '\n',
              file=sys.stderr, flush=True)

    def end(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def report(args: argparse.Namespace, problem: Any, checks: Sequence[Any]) -> int:
    """Evaluate the best trial against the defaults; write and print the outputs."""
    from optuna.trial import TrialState
    from mpc_follower.tools.tune.study import open_study
    study = open_study(problem)
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        print('tune: no trial has finished yet; nothing to report', file=sys.stderr)
        return EXIT_ERROR
    best = study.best_trial
    space, objective = problem.space, problem.objective
    tuned_cfg = apply(objective.base, {**space.fixed, **best.params})
    paths = list(objective.paths) + list(checks)
    defaults = objective.evaluate(objective.base, paths)
    tuned = objective.evaluate(tuned_cfg, paths)
    values = tuned_values(tuned_cfg, space)
    text = table(defaults, tuned, frozenset(p.name for p in checks))
    doc = result_document(study, best, values, defaults, tuned)
    files = write_outputs(args.output, values, args.nav2_name, text, doc)
    if not args.no_plots:
        from mpc_follower.tools.tune import plots
        plots.plot_history(study, args.output / 'history.png')
        plots.plot_pareto(study, best.number, args.output / 'pareto.png')
        first, plant = paths[0], objective.plants[0]
        plots.plot_tracking(first, run_path(objective.base, first, plant, objective.substeps),
                            run_path(tuned_cfg, first, plant, objective.substeps),
                            args.output / 'tracking.png')
    n = len(objective.paths)
    tuned_on = [float(np.mean([p.score for p in ev.paths[:n]])) for ev in (defaults, tuned)]
    line = (f'\nbest trial #{best.number} of {len(complete)}: score {tuned_on[1]:.4g} against '
            f"the defaults' {tuned_on[0]:.4g} on the paths tuned on")
    if checks:
        line += f', {tuned.score:.4g} against {defaults.score:.4g} with the check paths'
    print(line)
    print(text)
    print(f'\n# {files["node"]} (this node; {files["nav2"]}: Nav2\'s layout)')
    print(files['node'].read_text(), end='')
    return EXIT_OK


def run(args: argparse.Namespace) -> int:
    """Run the study of ``args`` and report; return the exit code."""
    from mpc_follower.tools.tune.study import open_study, run_workers
    if args.workers < 1 or args.plants < 1 or args.heartbeat < 1 or \
            (args.trials is not None and args.trials < 1):
        print('tune: --workers, --plants, --heartbeat and --trials must be >= 1',
              file=sys.stderr)
        return EXIT_USAGE
    try:
        problem, spec, checks, params = _problem(args)
        args.output.mkdir(parents=True, exist_ok=True)
        study = open_study(problem)
    except InputError as exc:
        print(f'tune: {exc}', file=sys.stderr)
        return EXIT_ERROR
    objective = problem.objective
    from optuna.trial import TrialState
    finished = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    print(f'study {problem.study!r} at {problem.storage}: {len(finished)} trials finished')
    print(f'params: {params.source}; paths: {", ".join(p.name for p in objective.paths)}'
          + (f'; check paths: {", ".join(p.name for p in checks)}' if checks else ''))
    print(f'plant: {spec.describe()}; {len(objective.plants)} plant(s) per trial')
    print('space:\n' + problem.space.describe())
    budget = (f'{problem.trials} trials' if problem.trials else 'no trial limit') + \
        (f', {args.minutes:g} min' if args.minutes is not None else '')
    print(f'budget: {budget}, {args.workers} worker(s), seed {args.seed}', flush=True)
    progress = Progress(problem.trials, len(study.trials))
    completed = run_workers(problem, args.workers, progress)
    progress.end()
    code = report(args, problem, checks)
    if not completed:
        print('tune: interrupted; the finished trials are kept: run the same command to '
              'continue', file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line."""
    args = build_parser().parse_args(argv)
    from mpc_follower.tools.tune.study import import_optuna
    try:
        import_optuna()
    except ImportError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_USAGE
    return run(args)


if __name__ == '__main__':
    sys.exit(main())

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
The Optuna study: storage, the problem it holds, workers, the shared budget, resilience.

* **Storage.** Any URL that Optuna's RDB storage takes: by default an embedded SQLite file
  under the output directory, so that a second run of the same command continues the study;
  PostgreSQL or MySQL to share one study between machines. The study records a fingerprint
  of its problem (base configuration, paths, plants, space, weights): a run with another
  problem is refused rather than mixed into it.
* **Workers.** ``--workers K`` starts K processes, each with its own connection to the
  storage and its own sampler (TPE, seeded ``seed + 7919 k`` plus the trials already made, so
  that workers and resumed runs do not repeat each other's proposals); machines sharing a
  storage are workers too. Trial numbers come from the storage, so none is duplicated.
* **Budget.** ``--trials N`` is the study's total, shared by every worker and machine: a worker
  starts a trial only while fewer than N are complete or running, and a trial that finds N
  trials before it (two workers starting at the same instant) is pruned unrun, flagged
  ``over_budget``. ``--minutes M``: no trial starts after M minutes.
* **Resilience.** Finished trials are in the storage the moment they finish; Ctrl-C fails the
  trials running then and keeps the rest. Each running trial beats a heartbeat; a worker that
  dies (SIGKILL, a lost machine) leaves its trial running with a stale heartbeat, which the
  next trial of any worker marks failed, and retries once with the same parameters. A worker
  killed between making its trial and the trial's first heartbeat leaves a running trial with
  no heartbeat at all, which Optuna's stale check never sees (it would count against the
  budget for ever): such a trial is stale once it started more than the grace period ago.
* **Seed.** One worker and ``--seed``: the same trials in the same order, and the same scores
  (the plants are drawn from the seed; the score is on sim time). Several workers: every
  score is still reproducible from its parameters, but which parameters are proposed depends
  on the order in which the workers' trials finish.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import datetime
import hashlib
import json
import multiprocessing
import os
import signal
import socket
import time
from typing import Any, Callable, Optional
import warnings

from mpc_follower.tools.tune.inputs import InputError
from mpc_follower.tools.tune.objective import Objective
from mpc_follower.tools.tune.space import apply, SearchSpace, values_of

INSTALL_HINT = "tune needs Optuna: pip install 'mpc_follower[tune]' (or pip install optuna)"
WORKER_SEED_STRIDE = 7919


def import_optuna() -> Any:
    """Return the optuna module, or raise ``ImportError`` with the one-line install hint."""
    try:
        import optuna
    except ImportError:
        raise ImportError(INSTALL_HINT) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings('ignore', category=optuna.exceptions.ExperimentalWarning)
    return optuna


@dataclass(frozen=True)
class Problem:
    """Everything a worker needs: the objective, the space, the budget and the storage."""

    objective: Objective
    space: SearchSpace
    storage: str
    study: str
    trials: Optional[int]             # the study's total; None: no trial budget
    deadline: Optional[float]         # epoch s after which no trial starts; None: none
    seed: Optional[int]
    heartbeat: int                    # s between heartbeats; stale after twice that

    def fingerprint(self) -> str:
        """Return a digest of what the scores depend on (not the budget or the storage)."""
        o = self.objective
        doc = {'base': o.base.as_dict(), 'weights': dict(o.weights), 'substeps': o.substeps,
               'plants': [_changed(p) for p in o.plants],
               'paths': [[p.name, hashlib.sha1(p.points.tobytes()).hexdigest(), p.start,
                          p.goal_yaw] for p in o.paths],
               'space': [repr(d) for d in self.space.dimensions],
               'fixed': dict(self.space.fixed)}
        return hashlib.sha1(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _changed(plant: Any) -> dict[str, Any]:
    """Return a plant's fields that differ from their defaults (new sim fields change none)."""
    return {f.name: getattr(plant, f.name) for f in dataclasses.fields(plant)
            if getattr(plant, f.name) != f.default}


_STORAGE_CLASS: Any = None
STORAGE_ATTEMPTS = 3     # of opening a storage that other processes set up at the same time


def storage_class() -> Any:
    """
    Return Optuna's ``RDBStorage`` with a stale check that also sees silent trials.

    A silent trial is running, has no heartbeat and started more than the grace period ago:
    its worker died before the first beat. Optuna leaves such a trial running (its check
    only compares the heartbeats there are); here it is stale like one whose beats stopped,
    so ``fail_stale_trials`` fails it and the retry callback runs it again.
    """
    global _STORAGE_CLASS
    if _STORAGE_CLASS is not None:
        return _STORAGE_CLASS
    optuna = import_optuna()
    import sqlalchemy
    from optuna.storages._rdb import models      # the heartbeat table: no public reader
    from optuna.trial import TrialState

    class TuneStorage(optuna.storages.RDBStorage):
        def _get_stale_trial_ids(self, study_id: int) -> list[int]:
            stale = list(super()._get_stale_trial_ids(study_id))
            since = datetime.datetime.now() - datetime.timedelta(seconds=self.grace_period)
            old = [t._trial_id for t in self.get_all_trials(
                study_id, deepcopy=False, states=(TrialState.RUNNING,))
                if t.datetime_start is not None and t.datetime_start < since]
            if not old:
                return stale
            table = models.TrialHeartbeatModel.__table__
            with self.engine.connect() as connection:
                beating = set(connection.execute(sqlalchemy.select(table.c.trial_id).where(
                    table.c.trial_id.in_(old))).scalars())
            return stale + [i for i in old if i not in beating and i not in stale]

    _STORAGE_CLASS = TuneStorage
    return TuneStorage


def make_storage(url: str, heartbeat: int) -> Any:
    """Return the RDB storage at ``url``, with heartbeats and one retry of a stale trial."""
    optuna = import_optuna()
    kwargs: dict[str, Any] = {}
    if url.startswith('sqlite'):
        # Several processes write one file: wait for its lock rather than fail at once.
        kwargs['engine_kwargs'] = {'connect_args': {'timeout': 60}}
    storages = optuna.storages
    if hasattr(storages, 'RetryHeartbeatStaleTrialCallback'):  # its newer name
        kwargs['heartbeat_stale_trial_callback'] = \
            storages.RetryHeartbeatStaleTrialCallback(max_retry=1)
    else:
        kwargs['failed_trial_callback'] = storages.RetryFailedTrialCallback(max_retry=1)
    import sqlalchemy
    for attempt in range(STORAGE_ATTEMPTS):
        try:
            return storage_class()(url, heartbeat_interval=heartbeat,
                                   grace_period=2 * heartbeat, **kwargs)
        except sqlalchemy.exc.IntegrityError:
            # A new file that another process set up at the same moment: both made the
            # tables, both stamped the schema version, one stamp failed. It is there now.
            if attempt + 1 == STORAGE_ATTEMPTS:
                raise
            time.sleep(0.1)


def open_study(problem: Problem) -> Any:
    """
    Create the study or load it; refuse one that holds another problem (``InputError``).

    A new study gets the base configuration as its first trial (where the space holds it),
    so that the defaults are scored in the same study and the search starts from them.
    """
    optuna = import_optuna()
    storage = make_storage(problem.storage, problem.heartbeat)
    try:
        study = optuna.create_study(storage=storage, study_name=problem.study,
                                    direction='minimize', load_if_exists=True)
    except optuna.exceptions.DuplicatedStudyError:          # another machine made it now
        study = optuna.load_study(storage=storage, study_name=problem.study)
    mine = problem.fingerprint()
    theirs = study.user_attrs.get('problem')
    if theirs is None:
        study.set_user_attr('problem', mine)
        defaults = values_of(problem.objective.base)
        if not study.trials and problem.space.contains(defaults):
            study.enqueue_trial({d.name: defaults[d.name] for d in problem.space.dimensions},
                                user_attrs={'defaults': True})
    elif theirs != mine:
        raise InputError(f'study {problem.study!r} holds trials of another problem (params, '
                         'paths, plant, space or weights differ): give another --study or '
                         '--output')
    return study


def counted(study: Any) -> list[Any]:
    """Return the trials that count against the budget: complete and running."""
    from optuna.trial import TrialState
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))


class _Interrupt:
    """
    Ctrl-C (SIGINT) in a worker, so that no trial is left running.

    Inside a trial it fails that trial (KeyboardInterrupt, which Optuna records as failed);
    between trials (where Optuna may have made a trial that no objective has yet) it is
    remembered, and the trial then starting fails at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self.in_trial = False

    def __call__(self, signum: int, frame: Any) -> None:
        self.requested = True
        if self.in_trial:
            raise KeyboardInterrupt

    def check(self) -> None:
        if self.requested:
            raise KeyboardInterrupt


def _objective(problem: Problem, study: Any, interrupt: _Interrupt) -> Callable[[Any], float]:
    optuna = import_optuna()
    worker = f'{socket.gethostname()}:{os.getpid()}'

    def objective(trial: Any) -> float:
        interrupt.in_trial = True
        try:
            interrupt.check()
            return scored(trial)
        finally:
            interrupt.in_trial = False

    def scored(trial: Any) -> float:
        trial.set_user_attr('worker', worker)      # on every trial: pruned and failed too
        if problem.trials is not None:
            ahead = [t for t in counted(study) if t.number < trial.number]
            if len(ahead) >= problem.trials:
                trial.set_user_attr('over_budget', True)
                raise optuna.TrialPruned('the budget was reached before this trial started')
        values = problem.space.suggest(trial)
        cfg = apply(problem.objective.base, values)
        evaluation = problem.objective.evaluate(cfg)
        for name, value in evaluation.summary().items():
            trial.set_user_attr(name, value)
        trial.set_user_attr('paths', {p.path: p.score for p in evaluation.paths})
        return evaluation.score
    return objective


def budget_left(problem: Problem, study: Any) -> bool:
    """Whether another trial may start (trial budget and deadline)."""
    if problem.deadline is not None and time.time() >= problem.deadline:
        return False
    return problem.trials is None or len(counted(study)) < problem.trials


def work(problem: Problem, index: int = 0,
         progress: Optional[Callable[[Any], None]] = None) -> int:
    """
    Run trials until the budget is spent (one worker); return how many this worker ran.

    Ctrl-C (SIGINT) raises KeyboardInterrupt here once Optuna has failed the running trial;
    the finished trials are in the storage already.
    """
    optuna = import_optuna()
    storage = make_storage(problem.storage, problem.heartbeat)
    study = optuna.load_study(storage=storage, study_name=problem.study)
    seed = None if problem.seed is None else \
        problem.seed + WORKER_SEED_STRIDE * index + len(study.trials)
    startup = 10 if problem.trials is None else max(3, min(10, problem.trials // 4))
    study.sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=startup,
                                               multivariate=True)
    interrupt = _Interrupt()
    objective = _objective(problem, study, interrupt)
    callbacks = [] if progress is None else [lambda s, t: progress(s)]
    previous = signal.signal(signal.SIGINT, interrupt)
    ran = 0
    try:
        while budget_left(problem, study):
            interrupt.check()
            study.optimize(objective, n_trials=1, callbacks=callbacks)
            ran += 1
        interrupt.check()
    finally:
        signal.signal(signal.SIGINT, previous)
    return ran


def _work_in_process(problem: Problem, index: int) -> None:
    try:
        work(problem, index)
    except KeyboardInterrupt:   # Optuna has failed the running trial; the others are kept
        pass


def run_workers(problem: Problem, workers: int, progress: Callable[[Any], None],
                poll: float = 2.0) -> bool:
    """
    Run ``workers`` worker processes (1: in this process) until the budget is spent.

    ``progress(study)`` is called as trials finish. Returns False if interrupted (Ctrl-C).
    """
    study = open_study(problem)
    if workers <= 1:
        try:
            work(problem, 0, progress)
        except KeyboardInterrupt:
            return False
        return True
    ctx = multiprocessing.get_context('spawn')
    procs = [ctx.Process(target=_work_in_process, args=(problem, k), daemon=False)
             for k in range(workers)]
    for p in procs:
        p.start()
    done = -1
    interrupted = False
    try:
        while any(p.is_alive() for p in procs):
            for p in procs:
                p.join(timeout=poll / len(procs))
            n = len(study.get_trials(deepcopy=False))
            if n != done:
                done = n
                progress(study)
    except KeyboardInterrupt:
        interrupted = True
        for p in procs:     # they had Ctrl-C too: each fails its running trial and ends
            p.join(timeout=30.0)
            if p.is_alive():
                p.terminate()
                p.join()
    progress(study)
    return not interrupted

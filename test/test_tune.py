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
``tune``: a small budget beats the defaults, workers share one study, a killed worker.

Every run is the console script as a process, on short paths with small budgets; nothing is
timed (the objective is on sim time). The studies are Optuna's own SQLite storage, read back
here with Optuna.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Sequence

import optuna
from optuna.trial import TrialState
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import find_executable, TestNode
import sqlalchemy.exc
from test_params import get_parameters
import yaml

from mpc_follower.core.config import MpcConfig
from mpc_follower.tools.tune.study import make_storage

DEADLINE = 900.0      # s: a generous bound on one run on a loaded machine, never asserted
# A drive train the controller is not told (0.15 s dead time, 0.25 s lags, each varied within
# its interval): at the default 0.5 m/s the robot overshoots the goal by about 0.2 m.
PLANT = ('--plant-value', 'input_delay=0.15,0.1,0.2',
         '--plant-value', 'linear_time_constant=0.25,0.2,0.3',
         '--plant-value', 'angular_time_constant=0.25,0.2,0.3', '--plants', '2')
TUNING_PATHS = ('--path', 'sine:{length: 2.5}', '--path', 'straight_line:{length: 2.0}')
UNSEEN_PATH = 'circle:{radius: 1.0, laps: 0.25}'
SPACE = {'desired_linear_vel': {'low': 0.05, 'high': 0.5, 'log': True}}
# A quick problem for the tests of the study itself.
QUICK = ('--path', 'sine:{length: 2.0}', '--plant-value', 'angular_time_constant=0.3,0.2,0.4',
         '--plants', '2', '--no-plots')


def tune(args: Sequence[str], timeout: float = DEADLINE) -> subprocess.CompletedProcess:
    """Run the ``tune`` console script to its end; return it (output captured)."""
    return subprocess.run([find_executable('tune'), *args], capture_output=True, text=True,
                          timeout=timeout)


def load(out: Path, heartbeat: int = 10) -> optuna.Study:
    """Load the study of an output directory with Optuna."""
    return optuna.load_study(study_name='tune',
                             storage=make_storage(f'sqlite:///{out / "study.db"}', heartbeat))


def tune_ten_trials(out: Path) -> None:
    """Tune 10 trials on two short paths and a plant the defaults handle poorly, into ``out``."""
    space = out / 'space.yaml'
    space.write_text(yaml.safe_dump(SPACE))
    proc = tune([*TUNING_PATHS, '--check-path', UNSEEN_PATH, *PLANT, '--space', str(space),
                 '--trials', '10', '--seed', '0', '--output', str(out)])
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_a_small_budget_beats_the_defaults_and_its_fragment_loads_into_the_controller(
        tmp_path, domain_id, node_processes):
    """
    Ten trials beat the defaults on every path; the node fragment loads into a controller.

    One test, not two on a shared study: pytest-xdist may run two tests of a module on two
    workers, and each would tune its own (about 20 s of CPU).
    """
    tuned = tmp_path
    tune_ten_trials(tuned)
    doc = json.loads((tuned / 'result.json').read_text())
    assert doc['trials']['complete'] == 10, doc['trials']
    defaults, best = doc['defaults_figures'], doc['tuned_figures']
    assert set(defaults['paths']) == {'sine:{length: 2.5}', 'straight_line:{length: 2.0}',
                                      UNSEEN_PATH}
    for name, d in defaults['paths'].items():
        t = best['paths'][name]
        assert t['score'] < d['score'], (name, d['score'], t['score'])
    # The defaults pass the goal and stand there; the tuned values reach it on every run.
    assert defaults['summary']['reached'] < 1.0, defaults['summary']
    assert best['summary']['reached'] == 1.0, best['summary']
    assert best['summary']['goal_position'] < defaults['summary']['goal_position']
    for name in ('history.png', 'pareto.png', 'tracking.png', 'table.md', 'best_nav2.yaml'):
        assert (tuned / name).stat().st_size > 0, name
    nav2 = yaml.safe_load((tuned / 'best_nav2.yaml').read_text())
    node = yaml.safe_load((tuned / 'best.yaml').read_text())
    assert nav2['controller_server']['ros__parameters']['FollowPath'] == \
        node['mpc_follower']['ros__parameters'] == doc['tuned']

    # The fragment loads into the controller as it is.
    fragment = tuned / 'best.yaml'
    values = yaml.safe_load(fragment.read_text())['mpc_follower']['ros__parameters']
    assert set(values) == {'state_weights', 'input_weights', 'terminal_weight', 'horizon',
                           'desired_linear_vel'}
    MpcConfig.from_mapping(values)
    node_processes.start('controller', ros_args=['--params-file', str(fragment)])
    with TestNode(domain_id) as probe:
        got = get_parameters(probe, 'mpc_follower', sorted(values))
    for name, value in values.items():
        assert got[name] == pytest.approx(value), (name, got[name], value)
    assert got['state_weights'] != list(MpcConfig().state_weights)


def test_two_workers_share_one_study(tmp_path):
    proc = tune([*QUICK, '--trials', '6', '--workers', '2', '--output', str(tmp_path)])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    trials = load(tmp_path).get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    # Exactly the budget, once each: anything else is a trial pruned unrun at the budget.
    assert len(complete) == 6, [(t.number, t.state) for t in trials]
    assert all(t.state == TrialState.PRUNED and t.user_attrs.get('over_budget')
               for t in trials if t.state != TrialState.COMPLETE)
    assert sorted(t.number for t in trials) == list(range(len(trials)))
    # Both workers took part. Beside CPU hogs one may complete the whole budget while the
    # other waits for SQLite's lock; its trial is then the one pruned over the budget.
    assert len({t.user_attrs['worker'] for t in trials}) == 2, \
        [(t.number, t.state, t.user_attrs['worker']) for t in trials]
    assert sum(bool(t.user_attrs.get('defaults')) for t in complete) == 1
    # The same command again continues the study: the budget is spent, nothing is added.
    again = tune([*QUICK, '--trials', '6', '--workers', '2', '--output', str(tmp_path)])
    assert again.returncode == 0, again.stdout + again.stderr
    assert len(load(tmp_path).trials) == len(trials)


def test_a_storage_set_up_by_another_process_at_the_same_moment_is_opened(
        tmp_path, monkeypatch):
    """
    Two processes open a new SQLite file at once: both make the tables, one schema stamp fails.

    (Seen beside two CPU hogs: the killed-worker test below read the study while its worker
    created it.) The loser opens the storage the winner set up.
    """
    from mpc_follower.tools.tune import study as tune_study
    real = tune_study.storage_class()
    url = f'sqlite:///{tmp_path / "study.db"}'
    failures = []

    class Loser(real):
        def __init__(self, *args, **kwargs):
            if not failures:
                real(*args, **kwargs)           # the other process, first
                failures.append(1)
                raise sqlalchemy.exc.IntegrityError('INSERT INTO alembic_version', (),
                                                    Exception('UNIQUE constraint failed'))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(tune_study, 'storage_class', lambda: Loser)
    storage = make_storage(url, 1)
    assert failures == [1] and isinstance(storage, Loser)
    optuna.create_study(storage=storage, study_name='tune')
    assert [s.study_name for s in optuna.get_all_study_summaries(storage)] == ['tune']


def test_a_killed_worker_leaves_the_study_readable_and_resumable(tmp_path):
    args = [*QUICK, '--trials', '4', '--heartbeat', '1', '--output', str(tmp_path)]
    worker = subprocess.Popen([find_executable('tune'), *args], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    killed = None
    try:
        end = time.monotonic() + DEADLINE
        while killed is None and worker.poll() is None and time.monotonic() < end:
            try:
                trials = load(tmp_path, 1).get_trials(deepcopy=False)
            except KeyError:            # the storage is there, not the study yet
                trials = []
            if any(t.state == TrialState.COMPLETE for t in trials):
                # Frozen first, so that the trial seen running is the one in flight at the
                # kill (a loaded machine let one finish between the look and the kill).
                # The trial killed has all its parameters drawn, so that its retry must draw
                # the same (beside two hogs one was killed before it had any, and its retry
                # drew new ones).
                drawn = len(next(t for t in trials if t.state == TrialState.COMPLETE).params)
                os.kill(worker.pid, signal.SIGSTOP)
                try:
                    running = [t for t in load(tmp_path, 1).get_trials(deepcopy=False)
                               if t.state == TrialState.RUNNING and len(t.params) == drawn]
                except sqlalchemy.exc.OperationalError:   # frozen in a write: locked
                    running = []
                if running:
                    os.kill(worker.pid, signal.SIGKILL)
                    killed = running[0].number
                else:     # between two trials, before its parameters, or in a write: go on
                    os.kill(worker.pid, signal.SIGCONT)
            time.sleep(0.05)
    finally:
        if worker.poll() is None:
            worker.kill()
        worker.wait()
    assert killed is not None, 'the worker finished before it could be killed mid-trial'
    study = load(tmp_path, 1)
    assert study.trials[killed].state == TrialState.RUNNING   # readable, the trial in flight
    # Its heartbeat goes stale (or, killed before its first beat, it has none past the grace
    # period, as beside CPU hogs): it is failed (any worker does this before its next trial).
    end = time.monotonic() + DEADLINE
    while study.trials[killed].state == TrialState.RUNNING and time.monotonic() < end:
        optuna.storages.fail_stale_trials(study)
        time.sleep(0.2)
    assert study.trials[killed].state == TrialState.FAIL
    # The same command resumes: the budget is completed, the lost trial retried once.
    proc = tune(args)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    trials = load(tmp_path).trials
    assert sum(t.state == TrialState.COMPLETE for t in trials) == 4
    retry = getattr(optuna.storages, 'RetryHeartbeatStaleTrialCallback',   # newer name
                    getattr(optuna.storages, 'RetryFailedTrialCallback', None))
    retried = [t for t in trials if retry.retried_trial_number(t) == killed]
    assert len(retried) == 1 and retried[0].state == TrialState.COMPLETE
    assert retried[0].params == study.trials[killed].params


@pytest.mark.filterwarnings('ignore:Heartbeat of storage is supposed to be used')
def test_a_trial_whose_worker_died_before_its_first_heartbeat_is_failed_and_retried(tmp_path):
    # study.ask() makes a running trial and beats nothing: a worker killed right after it.
    storage = make_storage(f'sqlite:///{tmp_path / "study.db"}', 1)    # grace period 2 s
    study = optuna.create_study(storage=storage, study_name='tune')
    silent = study.ask({'x': optuna.distributions.FloatDistribution(0.0, 1.0)})
    beating = study.ask({'x': optuna.distributions.FloatDistribution(0.0, 1.0)})
    optuna.storages.fail_stale_trials(study)
    assert study.trials[silent.number].state == TrialState.RUNNING    # within its grace
    end = time.monotonic() + DEADLINE
    while study.trials[silent.number].state == TrialState.RUNNING and time.monotonic() < end:
        storage.record_heartbeat(beating._trial_id)       # alive: beats on
        optuna.storages.fail_stale_trials(study)
        time.sleep(0.2)
    trials = study.trials
    assert trials[silent.number].state == TrialState.FAIL
    assert trials[beating.number].state == TrialState.RUNNING
    # Retried once, with its parameters: the retry waits for the next worker.
    waiting = [t for t in trials if t.state == TrialState.WAITING]
    assert len(waiting) == 1 and waiting[0].params == trials[silent.number].params


def test_without_optuna_one_line_says_how_to_install_it():
    code = ('import sys; sys.modules["optuna"] = None\n'
            'from mpc_follower.tools.tune.cli import main\n'
            'sys.exit(main(["--trials", "1"]))\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == ''
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "pip install 'mpc_follower[tune]'" in lines[0], proc.stderr


def test_the_inputs_shapes_files_a_bag_the_plant_and_the_space(tmp_path):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    from mpc_follower.tools.tune.inputs import InputError
    from mpc_follower.tools.tune.plant import plant_spec, sample_plants
    from mpc_follower.tools.tune.sources import bag_paths, load_path
    from mpc_follower.tools.tune.space import load_space

    def path_msg(points, yaw=None):
        msg = PathMsg()
        for i, (x, y) in enumerate(points):
            pose = PoseStamped()
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            if yaw is not None:
                pose.pose.orientation.z = math.sin(yaw[i] / 2.0)
                pose.pose.orientation.w = math.cos(yaw[i] / 2.0)
            else:
                pose.pose.orientation.w = 1.0
            msg.poses.append(pose)
        return serialize_message(msg)

    # A bag written by rosbags: the same path twice, another with headings, and the
    # controller's predicted path on a topic of the same type (not taken).
    bag = tmp_path / 'bag'
    store = get_typestore(Stores.ROS2_JAZZY)
    line = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        path = writer.add_connection('/path', 'nav_msgs/msg/Path', typestore=store)
        other = writer.add_connection('/mpc_follower/predicted_path', 'nav_msgs/msg/Path',
                                      typestore=store)
        writer.write(path, 1, path_msg(line))
        writer.write(other, 2, path_msg([(5.0, 5.0), (6.0, 5.0)]))
        writer.write(path, 3, path_msg(line))
        writer.write(path, 4, path_msg([(0.0, 0.0), (0.0, 1.0)], yaw=[math.pi / 2] * 2))
    paths = bag_paths(bag)
    assert [p.points.shape for p in paths] == [(3, 2), (2, 3)]
    assert paths[0].start == (0.0, 0.0, 0.0) and paths[0].goal_yaw is None
    assert paths[1].goal_yaw == pytest.approx(math.pi / 2)
    assert paths[1].start == pytest.approx((0.0, 0.0, math.pi / 2))

    csv = tmp_path / 'route.csv'
    csv.write_text('x,y\n0,0\n1,1\n2,1\n')
    route = load_path(str(csv))
    assert route.start == pytest.approx((0.0, 0.0, math.pi / 4)) and route.length > 2.4
    assert load_path('sine:{length: 2.0}').points[-1, 0] == pytest.approx(2.0)
    with pytest.raises(InputError, match='neither a shape'):
        load_path('no_such_shape')

    spec = plant_spec({'input_delay': 0.1, 'horizon': 20}, None,
                      ['linear_time_constant=0.25,0.2,0.3', 'input_delay=0.15,0.1,0.2'])
    assert dict(spec.values) == {'input_delay': 0.15, 'linear_time_constant': 0.25}
    plants = sample_plants(spec, 5, seed=3)
    assert plants[0].input_delay == 0.15 and plants[0].time_constants[0] == 0.25
    delays = sorted(p.input_delay for p in plants[1:])
    # A Latin hypercube: one plant in each quarter of the interval.
    assert [int((d - 0.1) / 0.025) for d in delays] == [0, 1, 2, 3]
    assert sample_plants(spec, 5, seed=3) == plants
    with pytest.raises(InputError, match='must hold the value'):
        plant_spec({}, None, ['input_delay=0.3,0.1,0.2'])
    with pytest.raises(InputError, match='not a plant field'):
        plant_spec({}, None, ['horizon=3'])

    space_file = tmp_path / 'space.yaml'
    space_file.write_text('horizon: {low: 10, high: 12}\nterminal_weight: 3.0\n'
                          'state_weights.yaw: null\n')
    space = load_space(space_file, MpcConfig())
    assert {d.name for d in space.dimensions} == {
        'state_weights.xy', 'input_weights.v', 'input_weights.w', 'horizon'}
    assert dict(space.fixed) == {'terminal_weight': 3.0}
    space_file.write_text('desired_linear_vel: {low: 0.2, high: 1.5}\n')
    with pytest.raises(InputError, match='desired_linear_vel'):
        load_space(space_file, MpcConfig())

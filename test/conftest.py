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
Test session settings: ROS log files in the session's folder; nothing outlives the run.

Every ROS process of a test run (the in-process probe nodes, the node processes, the
command-line tools the tests start) writes its ROS log files under pytest's temporary
folder instead of ``~/.ros/log``. Node processes started through ``ros_helpers`` log to
their test's own ``tmp_path`` (``NodeProcess`` sets ``ROS_LOG_DIR`` there); this is the
default for everything else. Nodes a user starts outside the tests keep ROS's default.

A run stopped from outside (``scripts/test.sh`` passes SIGTERM and SIGINT on to pytest)
ends with everything it started, whichever process the signal reaches:

* SIGTERM is a KeyboardInterrupt in pytest and in each pytest-xdist worker, as SIGINT is:
  the test stops, its fixtures stop their nodes (SIGINT, then SIGKILL), the run ends;
* a worker is SIGTERMed by the kernel when the pytest process that started it dies, even by
  SIGKILL (``PR_SET_PDEATHSIG``, set here in the worker);
* every node process and command-line tool a test starts dies with the worker (or pytest)
  that started it, the same way (``die_with_parent`` in ``ros_helpers``; ``DIE_WITH_PARENT``
  as the ``preexec_fn`` of a direct ``subprocess`` call).

test/test_killed_run.py kills runs and checks that nothing of theirs survives.

Each test item gets ``rep_setup``, ``rep_call`` and ``rep_teardown`` (its phases' reports),
so that a fixture shared by several tests can tell, at a test's teardown, whether it passed
(and start its nodes afresh for the next test when it did not).
"""

import os
import signal
import threading
from typing import Any, Iterator

import pytest

from mpc_follower.tools.processes import die_with_parent_hook


def _interrupt(signum: int, frame: Any) -> None:
    """Turn a SIGTERM into what SIGINT gives: a KeyboardInterrupt, so teardown runs."""
    raise KeyboardInterrupt(f'signal {signal.Signals(signum).name}')


def pytest_configure(config: pytest.Config) -> None:
    """Stop on SIGTERM as on SIGINT; an xdist worker dies with its pytest process."""
    if threading.current_thread() is threading.main_thread():   # where signals go
        signal.signal(signal.SIGTERM, _interrupt)
        if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
            # A background job of a script ignores SIGINT: scripts/test.sh passes it on.
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if hasattr(config, 'workerinput'):
        hook = die_with_parent_hook()
        if hook is not None:
            hook()


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Any:
    """Keep each phase's report on its item (``item.rep_call`` etc.)."""
    report = yield
    setattr(item, f'rep_{report.when}', report)
    return report


@pytest.fixture(scope='session', autouse=True)
def ros_log_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Point ``ROS_LOG_DIR`` at a session folder for the whole test run; restore it after."""
    folder = str(tmp_path_factory.mktemp('ros_log'))
    previous = os.environ.get('ROS_LOG_DIR')
    os.environ['ROS_LOG_DIR'] = folder
    try:
        yield folder
    finally:
        if previous is None:
            os.environ.pop('ROS_LOG_DIR', None)
        else:
            os.environ['ROS_LOG_DIR'] = previous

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

"""The controller's logger: throttled per call site before rclpy's caller lookup."""

import os

from mpc_follower.nodes.log_gate import GatedLogger


class Recorder:
    """A logger that records what reaches it."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, level):
        return lambda message, **kwargs: self.calls.append((level, message, kwargs)) or True


def test_a_throttled_site_logs_once_a_period_and_each_site_on_its_own(monkeypatch):
    now = [100.0]
    monkeypatch.setattr('mpc_follower.nodes.log_gate.time.monotonic', lambda: now[0])
    inner = Recorder()
    log = GatedLogger(inner)
    for k in range(12):                 # 0.25 s apart: 3 s in all
        log.info(f'waiting {k}', throttle_duration_sec=1.0)
        log.error(f'failing {k}', throttle_duration_sec=10.0)
        log.warning(f'always {k}')
        now[0] += 0.25
    infos = [m for lv, m, _ in inner.calls if lv == 'info']
    assert infos == ['waiting 0', 'waiting 4', 'waiting 8']
    assert [m for lv, m, _ in inner.calls if lv == 'error'] == ['failing 0']
    assert len([m for lv, m, _ in inner.calls if lv == 'warning']) == 12
    # The throttle stays here; the other filters go to rclpy's logger as they are.
    assert all('throttle_duration_sec' not in kw for _, _, kw in inner.calls)
    log.info('first only', once=True)
    assert inner.calls[-1] == ('info', 'first only', {'once': True})
    assert log.name_of_the_inner_logger is not None     # everything else is the logger's


def test_rclpy_still_names_the_real_caller():
    from rclpy.logging import get_logger
    inner = get_logger('test_log_gate')
    log = GatedLogger(inner)
    logged = []
    for _ in range(3):
        logged.append(log.warning('named here', throttle_duration_sec=5.0))
    assert logged == [True, False, False]
    here = os.path.realpath(__file__)
    sites = [c for c in inner.contexts if os.path.realpath(c.file_path) == here]
    assert [c.function_name for c in sites] == ['test_rclpy_still_names_the_real_caller']

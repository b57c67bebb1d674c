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


"""The footprint tool's pieces: the profiling hook, the breakdown, the TF conversion."""

import math
import os
import signal
import sys
import time

from geometry_msgs.msg import Transform as TransformMsg
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from mpc_follower.conversions import transform_msg_to_transform
from mpc_follower.core.transforms import Transform
from mpc_follower.nodes.runner import PROFILE_ENV, profiled
from mpc_follower.tools import footprint


def _busy(seconds: float) -> None:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        sum(range(100))


def test_profiled_does_nothing_without_the_variable(tmp_path):
    with profiled({}):
        assert sys.getprofile() is None
        assert signal.getsignal(signal.SIGUSR1) is signal.SIG_DFL
    with profiled({PROFILE_ENV: str(tmp_path / 'out.prof')}):   # what the test above sees
        assert sys.getprofile() is not None
        assert signal.getsignal(signal.SIGUSR1) is not signal.SIG_DFL
    assert sys.getprofile() is None


def test_profiled_dumps_the_statistics_and_sigusr1_starts_over(tmp_path):
    path = str(tmp_path / 'out.prof')
    with profiled({PROFILE_ENV: path}):
        _busy(0.05)
        os.kill(os.getpid(), signal.SIGUSR1)   # dump of the first part, then start over
        first, _ = footprint.profile_breakdown(path)
        _busy(0.2)
    second, _ = footprint.profile_breakdown(path)
    assert 0.03 < first < 0.15
    assert second > 0.15
    assert signal.getsignal(signal.SIGUSR1) is signal.SIG_DFL


def test_breakdown_categories_add_up_to_the_profiled_total(tmp_path):
    path = str(tmp_path / 'out.prof')
    with profiled({PROFILE_ENV: path}):
        _busy(0.05)
    total, shares = footprint.profile_breakdown(path)
    assert shares[footprint.REST] == pytest.approx(total, rel=1e-6)
    assert sum(shares.values()) == pytest.approx(total, rel=1e-6)


def _msg(t, q) -> TransformMsg:
    msg = TransformMsg()
    msg.translation.x, msg.translation.y, msg.translation.z = t
    msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w = q
    return msg


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.tuples(finite, finite, finite), st.tuples(finite, finite, finite, finite))
def test_transform_msg_to_transform_is_what_the_constructor_gives(t, q):
    msg = _msg(t, q)
    try:
        expected = Transform(np.array(t, dtype=float), np.array(q, dtype=float))
    except ValueError as exc:
        with pytest.raises(ValueError, match=str(exc).replace('[', r'\[').replace(']', r'\]')):
            transform_msg_to_transform(msg)
        return
    got = transform_msg_to_transform(msg)
    assert got.translation.tobytes() == expected.translation.tobytes()
    assert got.rotation.tobytes() == expected.rotation.tobytes()
    assert not got.rotation.flags.writeable and not got.translation.flags.writeable


@pytest.mark.parametrize('t, q', [
    ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((0.0, math.inf, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0)),
    ((1e308, 1e308, 0.0), (0.0, 0.0, 0.0, 2.0)),
])
def test_transform_msg_to_transform_refuses_as_the_constructor(t, q):
    try:
        expected = Transform(np.array(t), np.array(q))
    except ValueError as exc:
        with pytest.raises(ValueError) as got:
            transform_msg_to_transform(_msg(t, q))
        assert str(got.value) == str(exc)
        return
    got = transform_msg_to_transform(_msg(t, q))
    assert got.translation.tobytes() == expected.translation.tobytes()
    assert got.rotation.tobytes() == expected.rotation.tobytes()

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

"""Property tests: random and degenerate paths and poses never break the follower."""

from hypothesis import given, HealthCheck, settings, strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np

from mpc_follower.core import MpcConfig, PathFollower, Status

_CFG = MpcConfig(horizon=8)
finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
anything = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.one_of(
    arrays(np.float64, st.tuples(st.integers(0, 30), st.sampled_from([2, 3])), elements=finite),
    arrays(np.float64, st.tuples(st.integers(0, 6), st.integers(0, 4)), elements=anything),
    arrays(np.float64, st.tuples(st.integers(2, 6), st.just(2)),
           elements=st.sampled_from([0.0, 1e-12, 1.0])),
))
def test_set_path_accepts_or_raises_value_error_only(path):
    f = PathFollower(_CFG)
    try:
        f.set_path(path)
    except ValueError:
        assert f.compute([0.0, 0.0, 0.0]).status is Status.NO_PATH
        return
    cmd = f.compute([0.0, 0.0, 0.0])
    assert np.isfinite(cmd.v) and np.isfinite(cmd.w)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=arrays(np.float64, st.tuples(st.integers(2, 25), st.just(2)),
                   elements=st.floats(-20, 20, allow_nan=False)),
       poses=st.lists(st.tuples(anything, anything, anything) | st.tuples(finite, finite, finite),
                      min_size=1, max_size=8))
def test_commands_are_always_finite_and_within_bounds(path, poses):
    f = PathFollower(_CFG)
    try:
        f.set_path(path)
    except ValueError:
        return
    prev = np.zeros(2)
    for pose in poses:
        cmd = f.compute(pose)
        assert np.isfinite(cmd.v) and np.isfinite(cmd.w)
        assert _CFG.v_lower <= cmd.v <= _CFG.max_linear_vel
        assert abs(cmd.w) <= _CFG.max_angular_vel
        if not Status.is_stop(cmd.status):
            assert abs(cmd.v - prev[0]) <= _CFG.max_linear_accel * _CFG.dt + 1e-9
        prev = np.array([cmd.v, cmd.w])
        if not np.all(np.isfinite(np.asarray(pose, dtype=float))):  # or beyond 1e9 m
            assert cmd.status is Status.INVALID_POSE

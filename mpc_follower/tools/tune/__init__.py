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
``tune``: controller weights and horizon found by search over the robot's own drive train.

One job per module: ``inputs`` (the params file), ``sources`` (the paths), ``plant`` (the
drive trains sampled within their intervals), ``space`` (the search space), ``objective``
(closed-loop runs and their score), ``study`` (Optuna: storage, workers, budget), ``report``
(fragments, table, JSON), ``plots`` and ``cli``. Optuna is an optional extra
(``pip install mpc_follower[tune]``); only ``study`` and ``cli`` need it. See docs/tuning.md.
"""

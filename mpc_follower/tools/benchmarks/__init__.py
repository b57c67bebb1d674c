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
The benchmark suites of ``benchmark`` (``tools/benchmark.py`` is their command line).

One module per job: ``measure`` (the statistics and the machine every benchmark reports),
``tick_time`` (the follower's tick time in closed loop), ``tracking`` (cross-track error of
the shared scenarios), ``checks`` (the targets, checked against one run's rows) and
``versus`` (the tick time of several source trees, alternating); ``sim_step`` times the
simulator's step of several trees (its own command line). A new suite (the latency of
another controller, say) is a module beside them that times with ``tick_time.drive`` or its
own loop and reports through ``measure``.
"""

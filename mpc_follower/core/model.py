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

"""Unicycle kinematics: continuous model, discretizations and the seed's linearization."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    a = np.asarray(angle, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def unicycle_dynamics(x: ArrayLike, u: ArrayLike) -> FloatArray:
    """Return xdot = f(x, u) = [v cos(yaw), v sin(yaw), w] (broadcasts over leading axes)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    v, w, yaw = u[..., 0], u[..., 1], x[..., 2]
    return np.stack([v * np.cos(yaw), v * np.sin(yaw), w], axis=-1)


def euler_step(x: ArrayLike, u: ArrayLike, dt: float) -> FloatArray:
    """One forward-Euler step of the unicycle (the MPC's prediction model)."""
    return np.asarray(x, dtype=float) + dt * unicycle_dynamics(x, u)


def exact_step(x: ArrayLike, u: ArrayLike, dt: float) -> FloatArray:
    """Integrate the unicycle exactly over dt with u held constant (zero-order hold)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    v, w, yaw = u[..., 0], u[..., 1], x[..., 2]
    dyaw = w * dt
    # sin(a + d) - sin(a) = 2 cos(a + d/2) sin(d/2); sinc form stays exact as w -> 0.
    half = 0.5 * dyaw
    chord = v * dt * np.sinc(half / np.pi)
    mid = yaw + half
    return np.stack([x[..., 0] + chord * np.cos(mid),
                     x[..., 1] + chord * np.sin(mid),
                     yaw + dyaw], axis=-1)


def linearize(x_nom: ArrayLike, u_nom: ArrayLike, dt: float,
              min_speed: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """
    Jacobians of the forward-Euler model at (x_nom[k], u_nom[k]), k = 0..N-1.

    This is the seed's A(k), B(k), evaluated at a nominal trajectory instead of the reference.
    ``min_speed`` clamps |v| in A's heading column from below (keeping its sign, + for 0) so
    that the linearization stays controllable where the nominal speed goes to zero.
    Returns A (N, 3, 3) and B (N, 3, 2).
    """
    x_nom = np.atleast_2d(np.asarray(x_nom, dtype=float))
    u_nom = np.atleast_2d(np.asarray(u_nom, dtype=float))
    n = x_nom.shape[0]
    yaw = x_nom[:, 2]
    v_lin = _clamp_speed(u_nom[:, 0], min_speed)
    c, s = np.cos(yaw), np.sin(yaw)
    zero = np.zeros(n)
    return _assemble(dt, (-v_lin * s * dt, v_lin * c * dt, c * dt, s * dt, zero, zero))


def _clamp_speed(v: FloatArray, min_speed: float) -> FloatArray:
    """Return v with |v| >= min_speed, keeping its sign (+ for 0)."""
    out = np.maximum(np.abs(v), min_speed)
    return np.copysign(out, v + 0.0, out=out)          # v + 0.0 turns -0.0 into +0.0


def _assemble(dt: float, entries: tuple[FloatArray, ...]) -> tuple[FloatArray, FloatArray]:
    """Build A (N, 3, 3) and B (N, 3, 2) from (A02, A12, B00, B10, B01, B11) per step."""
    a02, a12, b00, b10, b01, b11 = entries
    n = len(a02)
    a = np.tile(np.eye(3), (n, 1, 1))
    a[:, 0, 2] = a02
    a[:, 1, 2] = a12
    b = np.zeros((n, 3, 2))
    b[:, 0, 0] = b00
    b[:, 1, 0] = b10
    b[:, 0, 1] = b01
    b[:, 1, 1] = b11
    b[:, 2, 1] = dt
    return a, b


def rollout_euler(x0: ArrayLike, u: ArrayLike, dt: float) -> FloatArray:
    """Predict states k = 0..N from x0 under inputs u (N, 2) with forward Euler, vectorized."""
    x0, u, yaw = _headings(x0, u, dt)
    step = dt * u[:, 0]
    return _stack(x0, yaw, step * np.cos(yaw[:-1]), step * np.sin(yaw[:-1]))


def _headings(x0: ArrayLike, u: ArrayLike, dt: float
              ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return x0 and u as arrays, and the headings k = 0..N (exact for any discretization)."""
    x0 = np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    return x0, u, x0[2] + dt * np.concatenate(([0.0], np.cumsum(u[:, 1])))


def _stack(x0: FloatArray, yaw: FloatArray, dx: FloatArray, dy: FloatArray) -> FloatArray:
    """States (N+1, 3) from x0, the headings and the per-step displacements."""
    out = np.empty((len(yaw), 3))
    out[:, 2] = yaw
    out[0, :2] = x0[:2]
    out[1:, 0] = x0[0] + np.cumsum(dx)
    out[1:, 1] = x0[1] + np.cumsum(dy)
    return out


def _sinc_half(w: FloatArray, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return h = w dt / 2, S = sin(h) / h and dS/dh (a series near h = 0)."""
    h = (0.5 * dt) * np.asarray(w, dtype=float)
    sinc = np.empty_like(h)
    sinc.fill(1.0)
    np.divide(np.sin(h), h, out=sinc, where=h != 0.0)
    dsinc = h * (-1.0 / 3.0)
    np.divide(np.cos(h) - sinc, h, out=dsinc, where=np.abs(h) >= 1e-4)
    return h, sinc, dsinc


def exact_jacobian_entries(yaw: ArrayLike, u: ArrayLike, dt: float,
                           min_speed: float = 0.0) -> FloatArray:
    """
    Return the entries of ``linearize_exact``'s A and B that are not constant, vectorized.

    Rows (A[0,2], A[1,2], B[0,0], B[1,0], B[0,1], B[1,1]) of a (6, N) array, at headings
    ``yaw`` (N,) and inputs ``u`` (N, 2); the rest of A is the identity and B[2,1] = dt.
    """
    return entries_from_pairs(exact_jacobian_pairs(yaw, u, dt, min_speed))


def exact_jacobian_pairs(yaw: ArrayLike, u: ArrayLike, dt: float,
                         min_speed: float = 0.0) -> NDArray[np.complex128]:
    """Return ``exact_jacobian_entries`` as (3, N) complex pairs (see ``_jacobian_pairs``)."""
    u = np.asarray(u, dtype=float)
    pairs = np.empty((3, len(u)), dtype=complex)
    _jacobian_pairs(np.asarray(yaw, dtype=float), u, dt, min_speed, pairs)
    return pairs


def entries_from_pairs(pairs: NDArray[np.complex128]) -> FloatArray:
    """Return (3, N) complex pairs as the (6, N) rows (re0, im0, re1, im1, re2, im2), a copy."""
    n = pairs.shape[1]
    return pairs.view(float).reshape(3, n, 2).transpose(0, 2, 1).reshape(6, n).copy()


def _jacobian_pairs(yaw: FloatArray, u: FloatArray, dt: float, min_speed: float,
                    pairs: NDArray[np.complex128], forward: bool = False) -> None:
    """
    Write the Jacobian entries of ``exact_step`` at headings ``yaw`` (N,) into ``pairs``.

    ``pairs`` (3, N) complex: A[0,2] + i A[1,2], B[0,0] + i B[1,0], B[0,1] + i B[1,1]. With
    ``turn`` = exp(i (yaw_k + h_k)), the direction of each step's chord (h_k = w_k dt / 2),
    and positions as x + i y, each pair is one product: A[0,2] + i A[1,2] = i v dt S turn,
    B[0,0] + i B[1,0] = dt S turn (also the step per unit speed: dx + i dy = v dt S turn) and
    B[0,1] + i B[1,1] = (v dt^2 / 2) (dS/dh + i S) turn. ``forward``: every v >= 0 (the
    speed clamp is then one maximum).
    """
    v = u[:, 0]
    h, sinc, dsinc = _sinc_half(u[:, 1], dt)
    angle = yaw + h
    turn = np.empty(len(v), dtype=complex)
    np.cos(angle, out=turn.real)
    np.sin(angle, out=turn.imag)
    p2 = pairs[2]
    p2.real = dsinc
    p2.imag = sinc
    p2 *= (0.5 * dt * dt) * v
    p2 *= turn
    sinc *= dt
    sdt_turn = np.multiply(sinc, turn, out=pairs[1])
    speed = np.maximum(v, min_speed) if forward else _clamp_speed(v, min_speed)
    np.multiply(sdt_turn, speed, out=pairs[0])
    pairs[0] *= 1j


def linearize_exact(x_nom: ArrayLike, u_nom: ArrayLike, dt: float,
                    min_speed: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """
    Jacobians of ``exact_step`` (the zero-order-hold unicycle) at (x_nom[k], u_nom[k]).

    The MPC's prediction model: the exact discretization has none of forward Euler's bias
    (Euler cuts every arc a little: about 4 mm of steady cross-track error on a 2 m
    figure-eight at 0.5 m/s and 20 Hz). ``min_speed`` clamps |v| in the heading column as in
    ``linearize``. Returns A (N, 3, 3) and B (N, 3, 2).
    """
    x_nom = np.atleast_2d(np.asarray(x_nom, dtype=float))
    u_nom = np.atleast_2d(np.asarray(u_nom, dtype=float))
    return _assemble(dt, exact_jacobian_entries(x_nom[:, 2], u_nom, dt, min_speed))


def rollout_exact(x0: ArrayLike, u: ArrayLike, dt: float) -> FloatArray:
    """Predict states k = 0..N from x0 under inputs u (N, 2) with ``exact_step``, vectorized."""
    x0, u, yaw = _headings(x0, u, dt)
    chord = u[:, 0] * dt * np.sinc(0.5 * dt / np.pi * u[:, 1])
    mid = yaw[:-1] + 0.5 * dt * u[:, 1]
    return _stack(x0, yaw, chord * np.cos(mid), chord * np.sin(mid))


def rollout_exact_linearized(x0: ArrayLike, u: ArrayLike, dt: float, min_speed: float = 0.0
                             ) -> tuple[FloatArray, FloatArray]:
    """
    Return ``rollout_exact(x0, u, dt)`` and the Jacobian entries along it, in one pass.

    The same values as ``rollout_exact`` and ``exact_jacobian_entries(X[:-1, 2], u, ...)``
    ((6, N)), sharing their trigonometry: the MPC needs both every tick.
    """
    u = np.asarray(u, dtype=float)
    x = np.empty((len(u) + 1, 3))
    pairs = np.empty((3, len(u)), dtype=complex)
    rollout_exact_pairs(np.asarray(x0, dtype=float), u, dt, min_speed, x, pairs)
    return x, entries_from_pairs(pairs)


def rollout_exact_pairs(x0: FloatArray, u: FloatArray, dt: float, min_speed: float,
                        x: FloatArray, pairs: NDArray[np.complex128],
                        forward: bool = False) -> None:
    """
    Write ``rollout_exact_linearized``'s states into ``x`` (N+1, 3), its entries in ``pairs``.

    The MPC's per-tick form: ``pairs`` as ``exact_jacobian_pairs`` gives them, no new arrays
    beyond the temporaries, float arrays as given; ``forward`` as in ``_jacobian_pairs``.
    """
    n = len(u)
    x[0] = x0
    yaw = x[:, 2]
    np.add.accumulate(u[:, 1], out=yaw[1:])
    yaw[1:] *= dt
    yaw[1:] += x0[2]
    _jacobian_pairs(yaw[:-1], u, dt, min_speed, pairs, forward)
    step = u[:, 0] * pairs[1]                       # dx + i dy = v dt S turn
    path = np.add.accumulate(step, out=step)
    px, py, _ = x0.tolist()
    path += complex(px, py)
    x[1:, :2] = path.view(float).reshape(n, 2)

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
The unicycle's exact zero-order-hold step, its Jacobians and the angle wrap.

The prediction model of docs/method.md: x = (x, y, yaw) in m, m, rad, u = (v, w) in m/s,
rad/s, held constant over each step of dt s. The method's own A(k), B(k) (forward Euler's
Jacobians) are the first-order part, in w dt, of the Jacobians here.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: ArrayLike, out: FloatArray | None = None) -> FloatArray:
    """
    Wrap angles to [-pi, pi): the one convention of the package.

    Parameters
    ----------
    angle : float or array_like
        Angles (rad).
    out : ndarray, optional
        Where to write the result (may be ``angle`` itself, for an in-place wrap).

    Returns
    -------
    float or ndarray
        ``angle`` plus the multiple of 2 pi that puts it in [-pi, pi) (rad); a float for a
        float (no numpy call: the follower wraps a scalar every tick).

    """
    if out is None:
        if isinstance(angle, float):
            return (angle + math.pi) % _TWO_PI - math.pi
        return (np.asarray(angle, dtype=float) + math.pi) % _TWO_PI - math.pi
    np.add(angle, math.pi, out=out)
    np.remainder(out, _TWO_PI, out=out)
    out -= math.pi
    return out


def exact_step(x: ArrayLike, u: ArrayLike, dt: float) -> FloatArray:
    """
    Integrate the unicycle exactly over dt with u held constant (zero-order hold).

    Parameters
    ----------
    x : array_like, shape (..., 3)
        States (x, y, yaw) in m, m, rad.
    u : array_like, shape (..., 2)
        Inputs (v, w) in m/s, rad/s (broadcast against ``x``).
    dt : float
        Step (s).

    Returns
    -------
    ndarray, shape (..., 3)
        The states after dt; the yaw is not wrapped.

    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    v, w, yaw = u[..., 0], u[..., 1], x[..., 2]
    dyaw = w * dt
    # The step is a chord of the arc: length v dt S(h), S(h) = sin(h) / h, h = w dt / 2,
    # along the mean heading yaw + h; the sinc form stays exact as w -> 0.
    half = 0.5 * dyaw
    chord = v * dt * np.sinc(half / np.pi)
    mid = yaw + half
    return np.stack([x[..., 0] + chord * np.cos(mid),
                     x[..., 1] + chord * np.sin(mid),
                     yaw + dyaw], axis=-1)


def exact_pose_step(x: float, y: float, yaw: float, v: float, w: float,
                    dt: float) -> tuple[float, float, float]:
    """
    Return ``exact_step`` of one state in floats: ``(x, y, yaw)`` after ``dt``, yaw unwrapped.

    The simulator's step (ten a tick, one pose each): on three numbers numpy's cost per call
    is most of the work, so this is the same chord in ``math``, equal to ``exact_step`` to
    rounding.
    """
    dyaw = w * dt
    half = 0.5 * dyaw
    chord = v * dt * (math.sin(half) / half if half != 0.0 else 1.0)
    mid = yaw + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), yaw + dyaw


def _clamp_speed(v: FloatArray, min_speed: float) -> FloatArray:
    """Return v with |v| >= min_speed (m/s), keeping its sign (+ for 0)."""
    out = np.maximum(np.abs(v), min_speed)
    return np.copysign(out, v + 0.0, out=out)          # v + 0.0 turns -0.0 into +0.0


def _sinc_half(w: FloatArray, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return h = w dt / 2 (rad), S = sin(h) / h and dS/dh (a series near h = 0)."""
    h = (0.5 * dt) * np.asarray(w, dtype=float)
    sinc = np.empty_like(h)
    sinc.fill(1.0)
    np.divide(np.sin(h), h, out=sinc, where=h != 0.0)
    dsinc = h * (-1.0 / 3.0)
    np.divide(np.cos(h) - sinc, h, out=dsinc, where=np.abs(h) >= 1e-4)
    return h, sinc, dsinc


def exact_jacobian_pairs(yaw: ArrayLike, u: ArrayLike, dt: float,
                         min_speed: float = 0.0) -> ComplexArray:
    """
    Return the Jacobians of ``exact_step`` at headings ``yaw`` and inputs ``u``, as pairs.

    A_k = d x_{k+1} / d x_k is the identity but for A[0,2], A[1,2]; B_k = d x_{k+1} / d u_k
    has B[2,0] = 0 and B[2,1] = dt. The other entries come as complex pairs, row 0 + i row 1
    of a column (see ``_jacobian_pairs``).

    Parameters
    ----------
    yaw : array_like, shape (N,)
        Headings (rad) of the states linearized about.
    u : array_like, shape (N, 2)
        Inputs (v, w) in m/s, rad/s.
    dt : float
        Step (s).
    min_speed : float
        |v| is clamped from below to this (m/s, sign kept, + for 0) in A's heading column, so
        that the heading keeps steering the position where the nominal speed goes to zero.

    Returns
    -------
    ndarray, shape (3, N), complex
        A[0,2] + i A[1,2] (m/rad), B[0,0] + i B[1,0] (s), B[0,1] + i B[1,1] (m s/rad).

    """
    u = np.asarray(u, dtype=float)
    pairs = np.empty((3, len(u)), dtype=complex)
    _jacobian_pairs(np.asarray(yaw, dtype=float), u, dt, min_speed, pairs)
    return pairs


def _jacobian_pairs(yaw: FloatArray, u: FloatArray, dt: float, min_speed: float,
                    pairs: ComplexArray, forward: bool = False) -> None:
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


def rollout_exact_pairs(x0: FloatArray, u: FloatArray, dt: float, min_speed: float,
                        x: FloatArray, pairs: ComplexArray, forward: bool = False) -> None:
    """
    Roll ``exact_step`` out from ``x0`` and linearize along the way, in one pass, in place.

    The MPC's per-tick form: the rollout's chords are the pairs' ``B[0,0] + i B[1,0]`` times
    v, so the two share their trigonometry; no new arrays beyond the temporaries.

    Parameters
    ----------
    x0 : ndarray, shape (3,)
        Start state (m, m, rad).
    u : ndarray, shape (N, 2)
        Inputs (m/s, rad/s).
    dt : float
        Step (s).
    min_speed : float
        The speed clamp of ``exact_jacobian_pairs`` (m/s).
    x : ndarray, shape (N+1, 3)
        Receives the states k = 0..N (equal to repeated ``exact_step`` to rounding).
    pairs : ndarray, shape (3, N), complex
        Receives ``exact_jacobian_pairs(x[:-1, 2], u, dt, min_speed)``.
    forward : bool
        Every v >= 0 (the speed clamp is then one maximum; same values).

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

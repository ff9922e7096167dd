"""The laws of the SimCARS v1 simulator (docs/simcars-v1.md, "Simulator"), as functions on arrays of any common shape.

This is v1's own kinematic model, separate from our dynamic-bicycle ``envs.World``; every v1 number comes from it.

Controller, goal (v*, t*) in force at time t, speed v:
    a_cmd = clip((v* − v) / max(t* − t, dt), −b_max, +a_max)                                  (m/s²)
Look-ahead distance of the steering (N steps, τ = N·dt):
    d = v·τ + ½·ā·τ²,  ā = (a_prev + a_cmd)/(2N) + (N − 1)·a_cmd/N                              (m)
Kinematics (trapezoidal), state p, u (velocity vector), θ, ω, v, a_prev, a_vec, curvature κ, external a_ext:
    v̂ = v + ½(a_prev + a_cmd)·dt;  ω' = κ·½(v + v̂);  θ' = θ + ½(ω + ω')·dt
    a_vec' = a_cmd·(cos θ', sin θ') + a_ext;  u' = u + ½(a_vec + a_vec')·dt;  p' = p + ½(u + u')·dt
    v' = u'·(cos θ', sin θ')
TTC of i to j, Δp = p_j − p_i, Δu = u_i − u_j, φ the angle between Δp and Δu, and the combined half span
s = w_i/2 + (half extent of j's box across i's heading) — (w_i + w_j)/2 for parallel vehicles, i.e. i's width
for two equally wide ones ([X]: the spec names only that limit):
    cos φ ≥ 1/√((s/|Δp|)² + 1), i.e. Δp·Δu > 0 and |Δp|·tan φ ≤ s
    ⇒ TTC_ij = |Δp| / (|Δu| cos φ) = |Δp|² / (Δp·Δu)                                             (s)
Perfectly inelastic exchange along the centre line n = Δp/|Δp| (masses m ∝ length·width):
    v_c = (m_i u_i·n + m_j u_j·n)/(m_i + m_j),  Δu_i = (v_c − u_i·n)·n                           (m/s)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KinematicState", "speed_command", "lookahead_distance", "kinematic_step", "half_span",
           "time_to_collision", "inelastic_change"]


@dataclass
class KinematicState:
    """One v1 vehicle state per entry, all arrays of one shape: position ``px``, ``py`` (m), velocity ``ux``,
    ``uy`` (m/s), heading ``theta`` (rad), yaw rate ``omega`` (rad/s), speed along the heading ``speed`` (m/s),
    previous commanded acceleration ``a_prev`` and previous acceleration vector ``ax``, ``ay`` (m/s²)."""

    px: np.ndarray
    py: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    speed: np.ndarray
    a_prev: np.ndarray
    ax: np.ndarray
    ay: np.ndarray


def speed_command(goal_speed, goal_time, time, speed, dt: float, max_accel: float, max_brake: float):
    """a_cmd (m/s²) from goal speed (m/s) and goal time, current time (s) and speed (m/s)."""
    return np.clip((goal_speed - speed) / np.maximum(goal_time - time, dt), -max_brake, max_accel)


def lookahead_distance(speed, a_prev, a_cmd, steps: int, dt: float):
    """d (m) travelled in ``steps`` steps of ``dt`` s: the first at the mean of a_prev and a_cmd, then a_cmd."""
    tau = steps * dt
    mean_accel = (a_prev + a_cmd) / (2 * steps) + (steps - 1) * a_cmd / steps
    return speed * tau + 0.5 * mean_accel * tau * tau


def kinematic_step(state: KinematicState, a_cmd, kappa, a_ext_x, a_ext_y, dt: float) -> KinematicState:
    """The state one step of ``dt`` s later under a_cmd (m/s²), curvature κ (1/m) and a_ext (m/s²)."""
    speed_hat = state.speed + 0.5 * (state.a_prev + a_cmd) * dt
    omega = kappa * 0.5 * (state.speed + speed_hat)
    theta = state.theta + 0.5 * (state.omega + omega) * dt
    cos, sin = np.cos(theta), np.sin(theta)
    ax = a_cmd * cos + a_ext_x
    ay = a_cmd * sin + a_ext_y
    ux = state.ux + 0.5 * (state.ax + ax) * dt
    uy = state.uy + 0.5 * (state.ay + ay) * dt
    px = state.px + 0.5 * (state.ux + ux) * dt
    py = state.py + 0.5 * (state.uy + uy) * dt
    return KinematicState(px, py, ux, uy, theta, omega, ux * cos + uy * sin, np.asarray(a_cmd, dtype=np.float64),
                          ax, ay)


def half_span(theta, half_length, half_width, nx, ny):
    """Half extent (m) of boxes (heading θ, half length and width in m) along unit directions (nx, ny)."""
    cos, sin = np.cos(theta), np.sin(theta)
    return half_length * np.abs(cos * nx + sin * ny) + half_width * np.abs(cos * ny - sin * nx)


def time_to_collision(dpx, dpy, dux, duy, span):
    """TTC (s) from Δp = p_j − p_i (m), Δu = u_i − u_j (m/s) and the combined half span s (m); ∞ where the
    relative motion misses j or does not close in (module docstring)."""
    closing = dpx * dux + dpy * duy
    distance2 = dpx * dpx + dpy * dpy
    # tan φ ≤ s/|Δp|  ⇔  |Δp × Δu|·|Δp| ≤ s·(Δp·Δu)
    miss = np.abs(dpx * duy - dpy * dux) * np.sqrt(distance2)
    hits = (closing > 0) & (miss <= span * closing)
    return np.where(hits, distance2 / np.where(hits, closing, 1.0), np.inf)


def inelastic_change(nx, ny, uix, uiy, mi, ujx, ujy, mj):
    """Δu_i (m/s, two arrays) of body i in a perfectly inelastic exchange with j along unit n (module docstring)."""
    vi, vj = uix * nx + uiy * ny, ujx * nx + ujy * ny
    change = (mi * vi + mj * vj) / (mi + mj) - vi
    return change * nx, change * ny

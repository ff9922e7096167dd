"""Front-wheel-drive dynamic single-track ("bicycle") model, air drag and the integration step (docs/method.md,
"Dynamics: the dynamic bicycle", "Air drag", "Integration"). Every function is elementwise over arrays of any common
shape ``(...)`` (the World passes (B, N)); vectors are passed as separate x / y arrays; units are SI (m, s, rad, N, N·m,
kg).

Forces on a car at time t (heading θ, velocity v, yaw rate ω, motor torque T, steering angle δ):

    d = (cos θ, sin θ);  u = v·d (longitudinal speed);  v_lat = cross(d, v) = −v_x sin θ + v_y cos θ
    F_x = T / r_w                                        (front wheels driven, rear undriven)
    α_f = δ − (v_lat + L_a ω) / |u|,   α_r = −(v_lat − L_a ω) / |u|      (small-angle slip, no atan)
    α_f, α_r clamped to [−α_max, α_max];  F_yf = C α_f,  F_yr = C α_r
    f_f = R(δ)·(F_x, F_yf),  f_r = (0, F_yr)                              (car frame)
    τ_tyre = L_a f_f,y − L_a F_yr,   F_tyre = R(θ)·(f_f + f_r)             (world frame)
    a = (F_env + F_tyre) / m,   α = (τ_env + τ_tyre) / I

Air drag: F_drag = −(v/|v|)·½ ρ |v|² A_d (ρ = 1.2578 kg/m³; zero at v = 0; 357.15 N at 30 m/s for 0.631 m²).

Integration (dt = 0.04 s, explicit Euler for velocities, semi-implicit for positions and heading; the heading is
never wrapped):

    v(t+dt) = v(t) + a(t)·dt,   p(t+dt) = p(t) + v(t+dt)·dt,
    ω(t+dt) = ω(t) + α(t)·dt,   θ(t+dt) = θ(t) + ω(t+dt)·dt

Numerical guard (docs/deviations.md, "Division guards"): at |u| = 0 the reference divides by zero. IEEE gives ±∞ for a
non-zero numerator, which the clamp turns into ±α_max exactly as in the reference; the one undefined case 0/0 (a car at
rest, no lateral motion) would be NaN in the reference and is 0 here (no slip).
"""

from __future__ import annotations

import numpy as np

from .vehicles import AIR_DENSITY


def longitudinal_speed(cos_h, sin_h, vx, vy):
    """u = v·d (m/s), d = (cos θ, sin θ) the heading unit vector; negative when driving backwards."""
    return vx * cos_h + vy * sin_h


def lateral_speed(cos_h, sin_h, vx, vy):
    """v_lat = cross(d, v) = −v_x sin θ + v_y cos θ (m/s), positive to the left of the heading."""
    return cos_h * vy - sin_h * vx


def drag_force(vx, vy, drag_area, air_density: float = AIR_DENSITY):
    """Air drag (F_x, F_y) in N: −v·½ρA_d|v| = −(v/|v|)·½ρ|v|²A_d; zero at rest."""
    speed = np.hypot(vx, vy)
    scale = -0.5 * air_density * drag_area * speed
    return scale * vx, scale * vy


def guarded_ratio(numerator, denominator):
    """numerator / denominator with IEEE ±∞ for x/0 (x ≠ 0) and 0 for 0/0 (the reference's NaN)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = numerator / denominator
    return np.where((denominator == 0.0) & (numerator == 0.0), 0.0, ratio)


def slip_angles(lateral, yaw_rate, steer, speed_abs, axle, max_slip):
    """Clamped small-angle slip angles (α_f, α_r) in rad, see the module docstring; NaN passes the clamp."""
    front = steer - guarded_ratio(lateral + axle * yaw_rate, speed_abs)
    rear = -guarded_ratio(lateral - axle * yaw_rate, speed_abs)
    return (np.maximum(np.minimum(front, max_slip), -max_slip),
            np.maximum(np.minimum(rear, max_slip), -max_slip))


def fwd_car_forces(cos_h, sin_h, vx, vy, yaw_rate, torque, steer, cos_s, sin_s,
                   axle, wheel_radius, cornering, max_slip):
    """Tyre force (F_x, F_y) in N (world frame) and tyre torque τ_tyre in N·m of the FWD bicycle (module docstring).

    Args (all (...) arrays or broadcastable scalars):
        cos_h, sin_h: cos/sin of the heading θ.  vx, vy: velocity (m/s).  yaw_rate: ω (rad/s).
        torque: motor torque T (N·m).  steer: steering angle δ (rad); cos_s, sin_s its cos/sin.
        axle: L_a (m).  wheel_radius: r_w (m).  cornering: C (N/rad).  max_slip: α_max (rad).
    """
    speed_abs = np.abs(longitudinal_speed(cos_h, sin_h, vx, vy))
    lateral = lateral_speed(cos_h, sin_h, vx, vy)
    alpha_front, alpha_rear = slip_angles(lateral, yaw_rate, steer, speed_abs, axle, max_slip)
    drive = torque / wheel_radius
    side_front = cornering * alpha_front
    side_rear = cornering * alpha_rear
    front_x = drive * cos_s - side_front * sin_s          # f_f = R(δ)·(F_x, F_yf)
    front_y = drive * sin_s + side_front * cos_s
    tyre_torque = axle * front_y - axle * side_rear
    body_x = front_x                                      # f_f + f_r in the car frame
    body_y = front_y + side_rear
    return cos_h * body_x - sin_h * body_y, sin_h * body_x + cos_h * body_y, tyre_torque


def accelerations(env_fx, env_fy, env_torque, tyre_fx, tyre_fy, tyre_torque, mass, inertia):
    """a = (F_env + F_tyre)/m (m/s², x and y) and α = (τ_env + τ_tyre)/I (rad/s²)."""
    return (env_fx + tyre_fx) / mass, (env_fy + tyre_fy) / mass, (env_torque + tyre_torque) / inertia


def integrate(px, py, vx, vy, heading, yaw_rate, ax, ay, yaw_accel, dt: float):
    """One step of the scheme of the module docstring: returns (p_x, p_y, v_x, v_y, θ, ω) at t + dt."""
    new_vx = vx + ax * dt
    new_vy = vy + ay * dt
    new_yaw_rate = yaw_rate + yaw_accel * dt
    return (px + new_vx * dt, py + new_vy * dt, new_vx, new_vy,
            heading + new_yaw_rate * dt, new_yaw_rate)

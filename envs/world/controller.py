"""The controller (``FullControlFWDCar``): an action (speed goal, lane goal) → motor torque and steering.
Elementwise over arrays of any common shape ``(...)``; times are integer frames, converted as the reference does
(``(goal_frame − frame)·frame_ms / 1000`` s, with integer milliseconds, so horizons round like the reference's).

Motor torque at time t (state at t):

    h_v = max(t_vg − t, 1 s);   a_req = (v_g − u)/h_v;   F_req = m·a_req − d·F_env(t);
    T = clamp(F_req·r_w, T_min, T_max),   T_max = 3260 N·m, T_min = −3260 N·m

The environment force is fed forward, so without collisions the longitudinal acceleration equals a_req until the
torque saturates (±17158 N at the wheel ≈ ±11.3 m/s² for a 1519 kg car). ``T_min`` is per body: the reference
gives the causing car of a counterfactual only −163 N·m (the missing ·20, docs/deviations.md, "The causing car's
brake"); SimCARS uses −3260 for every car unless ``WorldConfig.causing_min_torque`` says otherwise.

Steering at time t:

    h_δ = max(t_Lg − t, 5 s);   e = v(t)·h_δ;   P = p(t) + e;   P* = lane(L_g).map_point(P);   g = P* − p(t);
    φ = cross(e, g)/(e·g);      δ = clamp(0.2·φ, −0.616, 0.616)

(φ is the tangent of the angle from e to g; the 5 s floor means lane-goal times up to t + 5 s never matter,
docs/deviations.md, "Duplicate candidates".) The reference adds k_d·(φ(t) − φ(t−dt)) with k_d = 0; SimCARS leaves the
zero term out. Numerical guard (docs/deviations.md, "Division guards"): at e·g = 0 the reference computes ±∞·0.2 + 0·∞ =
NaN. Here a perpendicular target (cross ≠ 0) gives full lock ±0.616 rad towards it and a body at rest (e = 0, so cross =
e·g = 0) steers 0.

Gap keeping (a body started with ``World.do(..., keep_gap=True)``: the causing car of a counterfactual, which holds
an earlier *decision* but keeps its *reflexes*). Its speed goal is capped by the safe speed behind every body ahead
of it (centre distance s = d·Δ in (0, 100] m and lateral offset below the half-width sum, as for the headway):

    g = s − l/2 − l_j/2 (bumper gap),   v_l = max(v_j·d, 0),
    v_safe = −bτ + sqrt((bτ)² + v_l² + 2b·max(g − s0, 0)),   b = 4.5 m/s², τ = 1 s, s0 = 2.5 m,
    v_g' = min(v_g, min_j v_safe,j)

Gipps' safe speed (the speed from which a car that reacts after τ and then brakes at b stops s0 behind a leader
braking at b; SUMO's default Krauss model follows it, with SUMO's default b, τ and s0). Where it binds
(v_safe < v_g) the speed controller reaches v_safe within one step, as Krauss sets the speed to v_safe (the horizon
h_v becomes dt), within the torque clamp. A leader braking harder than b can still be run into.
"""

from __future__ import annotations

import numpy as np

from .dynamics import guarded_ratio

MAX_TORQUE = 3260.0          # N·m (= 163·20)
SPEED_HORIZON_MIN = 1.0      # s
STEER_HORIZON_MIN = 5.0      # s
STEER_GAIN = 0.2             # k_p
MAX_STEER = 0.616            # rad
GAP_DECEL = 4.5              # m/s², b of the gap keeping
GAP_REACTION = 1.0           # s, τ
GAP_STANDSTILL = 2.5         # m, s0
GAP_RANGE = 100.0            # m, the largest centre distance s of a body that is kept a gap to


def horizon_seconds(goal_frame, frame, frame_ms: float, minimum: float):
    """max((goal_frame − frame)·frame_ms/1000, minimum) in s; ``frame_ms`` = milliseconds per frame (40)."""
    return np.maximum((goal_frame - frame) * frame_ms / 1000.0, minimum)


def motor_torque(speed_goal, speed_goal_frame, frame: int, frame_ms: float, u, env_along, mass, wheel_radius,
                 min_torque, max_torque=MAX_TORQUE):
    """Motor torque T (N·m) of the speed controller.

    Args:
        speed_goal: (...) v_g (m/s).  speed_goal_frame: (...) frame of t_vg.  frame: current frame t.
        frame_ms: ms per frame.  u: (...) longitudinal speed (m/s).  env_along: (...) d·F_env(t) (N).
        mass: (...) kg.  wheel_radius: (...) m.  min_torque, max_torque: clamp (N·m).
    """
    horizon = horizon_seconds(speed_goal_frame, frame, frame_ms, SPEED_HORIZON_MIN)
    required = mass * ((speed_goal - u) / horizon) - env_along
    return np.minimum(np.maximum(required * wheel_radius, min_torque), max_torque)


def steering_angle(px, py, vx, vy, lane_goal_frame, frame: int, frame_ms: float, map_point):
    """Steering angle δ (rad) and the steering term φ of the lane controller.

    Args:
        px, py: (...) position (m).  vx, vy: (...) velocity (m/s).  lane_goal_frame: (...) frame of t_Lg.
        frame: current frame.  frame_ms: ms per frame.
        map_point: callable (x, y) → (x*, y*) mapping look-ahead points onto each body's goal-lane centre line
            (``LaneIndex.map_point`` bound to the goal lanes).
    Returns (δ, φ), each (...).
    """
    horizon = horizon_seconds(lane_goal_frame, frame, frame_ms, STEER_HORIZON_MIN)
    ex, ey = vx * horizon, vy * horizon
    target_x, target_y = map_point(px + ex, py + ey)
    gx, gy = target_x - px, target_y - py
    phi = guarded_ratio(ex * gy - ey * gx, ex * gx + ey * gy)
    return np.clip(STEER_GAIN * phi, -MAX_STEER, MAX_STEER), phi


def safe_speed(gap, leader_speed, decel=GAP_DECEL, reaction=GAP_REACTION, standstill=GAP_STANDSTILL):
    """Gipps' safe speed (m/s) of the gap keeping (module docstring) behind a leader at bumper gap ``gap`` (m)
    driving at ``leader_speed`` (m/s along the follower's heading; negative counts as 0)."""
    lead = np.maximum(leader_speed, 0.0)
    room = np.maximum(gap - standstill, 0.0)
    brake_time = decel * reaction
    return -brake_time + np.sqrt(brake_time * brake_time + lead * lead + 2.0 * decel * room)

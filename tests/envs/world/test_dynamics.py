"""Unit tests of the SCM's equations: vehicle constants, trigonometry, bicycle model, integration, controller,
contacts and headway (docs/method.md, "The World (SCM)")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simcars.envs.world import contacts, controller, dynamics
from simcars.envs.world.trig import TABLE_BINS, Trig, table_bins
from simcars.envs.world.vehicles import body_constants, body_params
from simcars.replay import ConfigError, Track


def a(*values):
    return np.array(values, dtype=np.float64)


# ----------------------------------------------------------------------------------------------- vehicles


def test_car_constants_of_the_spec_example():
    length, width, height, mass, axle, wheel = body_constants(4.5, 1.9, "Car", "highd")
    assert height == pytest.approx(1.5314)
    assert mass == pytest.approx(1518.85, abs=0.01)
    assert axle == pytest.approx(1.314)
    assert wheel == 0.19


def test_vru_nominal_values_in_the_ind_family_only():
    assert body_constants(0.0, 0.0, "pedestrian", "ind") == (0.25, 0.4, 1.6, 70.0, 0.01, 0.8)
    assert body_constants(0.0, 0.0, "bicycle", "exid")[3] == 110.0
    assert body_constants(2.0, 0.8, "motorcycle", "highd")[0] == 2.0      # highD: car formulas for every class
    with pytest.raises(ConfigError, match="positive finite box"):
        body_constants(0.0, 1.8, "car", "ind")


def test_body_params_inertia_and_naming_of_bad_tracks():
    track = Track(7, [1, 2], [[0, 0], [1, 0]], [0, 0], [[25, 0]] * 2, [[0, 0]] * 2, 4.5, 1.9, "car")
    params = body_params([track], "highd")
    assert params.inertia[0] == pytest.approx(0.0833 * params.mass[0] * (4.5**2 + 1.9**2))
    assert params.drag_area[0] == 0.631 and params.cornering[0] == 49675.0 and params.max_slip[0] == math.pi / 2
    flat = Track(9, [1], [[0, 0]], [0], [[0, 0]], [[0, 0]], 0.0, 0.0, "car")
    with pytest.raises(ConfigError, match="track 9"):
        body_params([flat], "highd")


# ----------------------------------------------------------------------------------------------- trig


def test_sine_table_truncates_and_mirrors():
    angles = a(0.0, 0.000357142842, -0.000357142842, math.pi, -3.141192654, 7.0)
    assert table_bins(a(-1e-12))[0] == TABLE_BINS - 1
    cos_t, sin_t = Trig(table=True).cos_sin(angles)
    bins = table_bins(angles)
    np.testing.assert_array_equal(cos_t, np.cos(bins * 2 * math.pi / TABLE_BINS))
    assert np.max(np.abs(cos_t - np.cos(angles))) < 2e-5 and np.max(np.abs(sin_t - np.sin(angles))) < 2e-5
    cos_m, sin_m = Trig(table=True, mirrored=True).cos_sin(angles)
    cos_r, sin_r = Trig(table=True).cos_sin(-angles)
    np.testing.assert_array_equal(cos_m, cos_r)
    np.testing.assert_array_equal(sin_m, -sin_r)
    # the reference's longitudinal speeds of car 3 (28 m/s at ±0.000357 rad) differ in the 8th digit
    assert 28 * Trig(table=True).cos_sin(a(0.000357142842))[0][0] == pytest.approx(27.99999829, abs=5e-9)
    assert 28 * Trig(table=True).cos_sin(a(-0.000357142842))[0][0] == pytest.approx(27.99999812, abs=5e-9)


# ----------------------------------------------------------------------------------------------- dynamics


def test_drag_at_30_m_s_is_357_n_and_zero_at_rest():
    fx, fy = dynamics.drag_force(a(30.0, 0.0, 0.0), a(0.0, 0.0, -20.0), 0.631)
    assert fx[0] == pytest.approx(-357.15231, abs=1e-5) and fy[0] == 0.0
    assert fx[1] == 0.0 and fy[1] == 0.0
    assert fy[2] == pytest.approx(0.5 * 1.2578 * 400 * 0.631)


def car_forces(heading=0.0, vx=20.0, vy=0.0, yaw_rate=0.0, torque=0.0, steer=0.0, axle=1.314):
    h, d = a(heading), a(steer)
    return dynamics.fwd_car_forces(np.cos(h), np.sin(h), a(vx), a(vy), a(yaw_rate), a(torque), d, np.cos(d),
                                   np.sin(d), axle, 0.19, 49675.0, math.pi / 2)


def test_straight_driving_gives_the_wheel_force_along_the_heading():
    fx, fy, tau = car_forces(heading=0.3, vx=20 * math.cos(0.3), vy=20 * math.sin(0.3), torque=-190.0)
    assert fx[0] == pytest.approx(-1000 * math.cos(0.3)) and fy[0] == pytest.approx(-1000 * math.sin(0.3))
    assert tau[0] == pytest.approx(0.0, abs=1e-9)


def test_steering_gives_the_bicycle_forces():
    steer, torque, axle, stiffness = -0.00826, -260.7478091, 1.314, 49675.0
    fx, fy, tau = car_forces(torque=torque, steer=steer)
    drive, side = torque / 0.19, stiffness * steer          # α_f = δ when driving straight
    assert fx[0] == pytest.approx(drive * math.cos(steer) - side * math.sin(steer))
    assert fy[0] == pytest.approx(drive * math.sin(steer) + side * math.cos(steer))
    assert tau[0] == pytest.approx(axle * fy[0])
    # the reference's first controlled step of car 1 (inputs in its image frame, so is the output): a =
    # (F_env + F_tyre)/m, up to its sine table (1.2e-5 here; the golden probe tests use the table and agree to 1e-9)
    mass = body_constants(4.5, 1.9, "car", "highd")[3]
    ax, ay, _ = dynamics.accelerations(a(-158.73436), a(0.0), a(0.0), fx, fy, tau, mass, 1.0)
    assert ax[0] == pytest.approx(-1.010268485, abs=3e-5) and ay[0] == pytest.approx(-0.2626659881, abs=3e-5)


def test_slip_angles_are_clamped_and_guarded_at_zero_speed():
    front, rear = dynamics.slip_angles(a(0.0, 1.0, 1e3), a(0.0, 0.0, 0.0), a(0.1, 0.0, 0.0), a(0.0, 0.0, 1.0),
                                       1.3, math.pi / 2)
    assert front[0] == pytest.approx(0.1) and rear[0] == 0.0                 # 0/0: no slip (reference: NaN)
    assert front[1] == -math.pi / 2 and rear[1] == -math.pi / 2              # x/0 → ∓∞ → clamped
    assert front[2] == -math.pi / 2 and rear[2] == -math.pi / 2
    fx, fy, tau = car_forces(vx=0.0, torque=100.0)
    assert np.isfinite([fx[0], fy[0], tau[0]]).all()


def test_integration_is_semi_implicit():
    px, py, vx, vy, heading, yaw_rate = dynamics.integrate(a(1.0), a(2.0), a(10.0), a(0.0), a(0.5), a(0.1),
                                                           a(2.0), a(-1.0), a(0.5), 0.04)
    assert vx[0] == pytest.approx(10.08) and vy[0] == pytest.approx(-0.04)
    assert px[0] == pytest.approx(1.0 + 10.08 * 0.04) and py[0] == pytest.approx(2.0 - 0.04 * 0.04)
    assert yaw_rate[0] == pytest.approx(0.12) and heading[0] == pytest.approx(0.5 + 0.12 * 0.04)


# ----------------------------------------------------------------------------------------------- controller


def test_torque_feeds_the_environment_force_forward_and_clamps():
    mass = 1518.9
    torque = controller.motor_torque(a(15.0), a(448.0), 324, 40.0, a(20.0), a(-158.73436), mass, 0.19,
                                     -3260.0)
    required = mass * (15.0 - 20.0) / 4.96 + 158.73436            # horizon (448 − 324)·40 ms = 4.96 s
    assert torque[0] == pytest.approx(required * 0.19)
    # without collisions the realised acceleration equals the requested one
    assert (torque[0] / 0.19 - 158.73436) / mass == pytest.approx((15.0 - 20.0) / 4.96)
    late = controller.motor_torque(a(0.0, 40.0), a(300.0, 300.0), 324, 40.0, a(20.0, 20.0), a(0.0, 0.0), mass,
                                   0.19, a(-3260.0, -3260.0))
    np.testing.assert_array_equal(late, [-3260.0, 3260.0])            # 1 s horizon floor, saturated
    weak = controller.motor_torque(a(0.0), a(300.0), 324, 40.0, a(20.0), a(0.0), mass, 0.19, -163.0)
    assert weak[0] == -163.0                                          # the reference's causing-car clamp


def band(target_y):
    return lambda x, y: (x, np.full_like(y, target_y))


def test_steering_looks_five_seconds_ahead_to_the_lane_centre():
    steer, phi = controller.steering_angle(a(437.4), a(-26.63), a(20.0), a(0.0), a(323.0), 323, 40.0,
                                           band(-22.5))
    assert phi[0] == pytest.approx(4.13 / 100.0)                      # Δy / (u·5 s); mirrored −0.0413 in the probe
    assert steer[0] == pytest.approx(0.2 * phi[0])
    far, _ = controller.steering_angle(a(0.0), a(0.0), a(20.0), a(0.0), a(523.0), 323, 40.0, band(8.0))
    assert far[0] == pytest.approx(0.2 * 8.0 / (20.0 * 8.0))          # goal 8 s away: 8 s look-ahead
    full, _ = controller.steering_angle(a(0.0), a(0.0), a(20.0), a(0.0), a(0.0), 323, 40.0, band(1e9))
    assert full[0] == controller.MAX_STEER


def test_steering_guards_division_by_zero():
    perpendicular = lambda x, y: (np.zeros_like(x), np.full_like(y, 5.0))  # noqa: E731  g ⟂ e
    steer, phi = controller.steering_angle(a(0.0), a(0.0), a(20.0), a(0.0), a(0.0), 0, 40.0, perpendicular)
    assert phi[0] == math.inf and steer[0] == controller.MAX_STEER
    resting, phi = controller.steering_angle(a(0.0), a(0.0), a(0.0), a(0.0), a(0.0), 0, 40.0, band(3.0))
    assert resting[0] == 0.0 and phi[0] == 0.0


# ----------------------------------------------------------------------------------------------- contacts


def box(x, y, heading=0.0, length=4.0, width=2.0):
    return (a(x), a(y), a(math.cos(heading)), a(math.sin(heading)), a(length / 2), a(width / 2))


def test_oriented_box_overlap():
    assert contacts.boxes_overlap(*box(0, 0), *box(3.9, 0))[0]
    assert contacts.boxes_overlap(*box(0, 0), *box(4.0, 0))[0]                 # touching counts (inclusive)
    assert not contacts.boxes_overlap(*box(0, 0), *box(4.01, 0))[0]
    # a diamond whose bounding box overlaps the square's corner but whose edges do not
    square = box(0, 0, 0.0, 2.0, 2.0)
    diamond = box(2.3, 2.3, math.pi / 4, 2.0, 2.0)
    assert not contacts.boxes_overlap(*square, *diamond)[0]
    assert contacts.boxes_overlap(*square, *box(1.6, 1.6, math.pi / 4, 2.0, 2.0))[0]


def test_corner_contact_of_a_corner_first_impact():
    # B overlaps A's rear-right corner by 0.1 m along x and 0.2 m across: A's corner (−2, −1) is inside B, 0.1 m
    # from B's front edge, which is its nearest edge point; B's corner inside A is no deeper, so A's corner wins
    qx, qy, nx, ny = contacts.contact(*box(0, 0), *box(-3.9, -1.8, 0.0))
    assert (qx[0], qy[0]) == pytest.approx((-1.9, -1.0))
    assert (nx[0], ny[0]) == pytest.approx((-1.0, 0.0))
    # the reference's defect variant differs (its fourth edge ends at the origin)
    reference = contacts.contact(*box(100, 50), *box(96.1, 48.2), exact=False)
    exact = contacts.contact(*box(100, 50), *box(96.1, 48.2))
    assert not np.allclose(np.concatenate(reference), np.concatenate(exact))


def test_corner_rule_turns_sideways_in_a_rear_end_crash_but_least_penetration_does_not():
    follower = box(-3.6, 0.01, 0.0, 4.8, 2.0)            # wider car 0.4 m into the rear of a 4.5 × 1.9 car
    leader = box(0.0, 0.0, 0.0, 4.5, 1.9)
    _, _, nx, ny = contacts.contact(*leader, *follower)
    assert abs(ny[0]) == pytest.approx(1.0)
    qx, qy, nx, ny = contacts.penetration_contact(*leader, *follower)
    assert (abs(nx[0]), ny[0]) == pytest.approx((1.0, 0.0))
    assert qx[0] == pytest.approx(-3.6 + 2.4)              # the follower's front corner penetrates deepest


def test_inelastic_force_stops_the_closing_speed_in_one_step_and_conserves_momentum():
    dt, mi, mj = 0.04, 1500.0, 1100.0
    vi, vj = a(20.0, 1.0), a(-10.0, 0.5)
    n = a(0.8, 0.6)
    q, pi, pj = a(0.5, 0.2), a(-1.0, 0.0), a(1.5, 0.5)
    fi = contacts.inelastic_contact_force(a(n[0]), a(n[1]), a(q[0]), a(q[1]), a(pi[0]), a(pi[1]),
                                          a(vi[0]), a(vi[1]), mi, a(vj[0]), a(vj[1]), mj, dt)
    fj = contacts.inelastic_contact_force(a(-n[0]), a(-n[1]), a(q[0]), a(q[1]), a(pj[0]), a(pj[1]),
                                          a(vj[0]), a(vj[1]), mj, a(vi[0]), a(vi[1]), mi, dt)
    force_i, force_j = a(fi[0][0], fi[1][0]), a(fj[0][0], fj[1][0])
    after_i, after_j = vi + force_i / mi * dt, vj + force_j / mj * dt
    assert after_i @ n == pytest.approx(after_j @ n, abs=1e-12)              # perfectly inelastic along n
    assert cross_free(after_i - vi, n) and cross_free(after_j - vj, n)       # no change across n
    np.testing.assert_allclose(mi * after_i + mj * after_j, mi * vi + mj * vj, atol=1e-9)
    assert fi[2][0] == pytest.approx((q[0] - pi[0]) * force_i[1] - (q[1] - pi[1]) * force_i[0])
    vc = (mi * (vi @ n) + mj * (vj @ n)) / (mi + mj)
    np.testing.assert_allclose(force_i, n * mi * (vc - vi @ n) / dt)


def cross_free(delta, n):
    return abs(delta[0] * n[1] - delta[1] * n[0]) < 1e-12


def headway(*pairs, widths=(1.9, 1.8)):
    """Headway of body 0 given body 1 at offset (dx, dy), body 0 heading θ: pairs = (dx, dy, θ)."""
    dx, dy, heading = pairs
    offsets_x = a(0.0, -dx, dx, 0.0).reshape(2, 1, 2)        # [j, world, i] = p_j − p_i
    offsets_y = a(0.0, -dy, dy, 0.0).reshape(2, 1, 2)
    half = 0.5 * a(*widths)
    valid = ~np.eye(2, dtype=bool)[:, None, :]
    return contacts.distance_headway(offsets_x, offsets_y, offsets_x**2 + offsets_y**2,
                                     np.cos(a(heading, 0.0))[None], np.sin(a(heading, 0.0))[None],
                                     ((half[:, None] + half[None, :]) ** 2)[:, None, :], valid)[0, 0]


def test_distance_headway_is_centre_to_centre_and_capped():
    assert headway(28.0, 0.0, 0.0) == 28.0                  # the spec's verified 28 m
    assert headway(-28.0, 0.0, 0.0) == 100.0                # behind
    assert headway(150.0, 0.0, 0.0) == 100.0                # capped
    assert headway(30.0, 1.84, 0.0) == 30.0                 # lateral offset below (1.9 + 1.8)/2
    assert headway(30.0, 1.86, 0.0) == 100.0                # ... and beyond it
    assert headway(0.0, 30.0, math.pi / 2) == pytest.approx(30.0)   # along the heading, whatever the axes

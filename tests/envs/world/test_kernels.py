"""The numba kernels give the values of the numpy formulas they replace bit for bit (signed zeros, infinities and
NaN positions included), on random inputs with special values mixed in."""

from __future__ import annotations

import numpy as np
import pytest
from bitwise import assert_identical

from simcars.envs.env_data import resolve_recording
from simcars.envs.world import contacts, controller, dynamics, kernels
from simcars.envs.world.world import World

SPECIAL = np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 1e-300, 0.616, -0.616])


def entries(rng, worlds, bodies):
    """(worlds, bodies) of a random set of entries, from np.nonzero as in the World."""
    mask = rng.random((worlds, bodies)) < 0.7
    mask[0, 0] = True
    return np.nonzero(mask)


def test_maximum_and_minimum_follow_numpy_on_special_values():
    for a in SPECIAL:
        for b in SPECIAL:
            assert_identical(kernels._maximum(a, b), np.maximum(a, b))
            assert_identical(kernels._minimum(a, b), np.minimum(a, b))
            assert_identical(kernels._guarded_ratio(a, b), dynamics.guarded_ratio(np.array([a]), np.array([b]))[0])


def test_motor_torques_equal_the_controller():
    rng = np.random.default_rng(0)
    shape = (3, 9)
    vx, vy, fx, fy = (rng.normal(0, s, shape) for s in (20.0, 2.0, 3e3, 3e3))
    heading = rng.uniform(-4, 4, shape)
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    speed_goal = rng.uniform(0, 40, shape)
    goal_frame = 100 + rng.integers(-80, 150, shape) + rng.choice([0.0, 0.5], shape)
    min_torque = rng.choice([-3260.0, -163.0], shape)
    mass, wheel_radius = rng.uniform(800, 3e4, 9), rng.choice([0.19, 0.5], 9)
    fx[0, :3] = SPECIAL[4:7]                              # infinite and NaN environment forces pass the clamp
    worlds, bodies = entries(rng, *shape)
    ours = kernels.motor_torques(worlds, bodies, vx, vy, cos_h, sin_h, fx, fy, speed_goal, goal_frame, min_torque,
                                 mass, wheel_radius, 100, 40.0, 3260.0, controller.SPEED_HORIZON_MIN)
    at = (worlds, bodies)
    u = vx[at] * cos_h[at] + vy[at] * sin_h[at]
    expected = controller.motor_torque(speed_goal[at], goal_frame[at], 100, 40.0, u,
                                       cos_h[at] * fx[at] + sin_h[at] * fy[at], mass[bodies], wheel_radius[bodies],
                                       min_torque[at], 3260.0)
    assert_identical(ours, expected)


def test_look_ahead_and_steering_equal_the_controller():
    rng = np.random.default_rng(1)
    shape = (2, 12)
    px, py = rng.uniform(0, 400, shape), rng.uniform(-30, 0, shape)
    vx, vy = rng.normal(0, 20, shape), rng.normal(0, 1, shape)
    vx[0, :2] = vy[0, :2] = 0.0                            # at rest: e = 0, φ = 0/0 → 0
    vy[0, 2] = 0.0
    goal_frame = 50 + rng.integers(-60, 300, shape) + rng.choice([0.0, 0.5], shape)
    centre = rng.uniform(-30, 0, shape)
    centre[0, 2] = py[0, 2]                                # target straight ahead along x: cross = 0
    worlds, bodies = entries(rng, *shape)
    at = (worlds, bodies)
    point_x, point_y, reach_x, reach_y = kernels.look_ahead(worlds, bodies, px, py, vx, vy, goal_frame, 50, 40.0,
                                                            controller.STEER_HORIZON_MIN)
    target_x, target_y = point_x, centre[at]              # a straight band's centre line
    steer, phi = kernels.steering(worlds, bodies, px, py, reach_x, reach_y, target_x, target_y,
                                  controller.STEER_GAIN, controller.MAX_STEER)
    expected_steer, expected_phi = controller.steering_angle(px[at], py[at], vx[at], vy[at], goal_frame[at], 50,
                                                             40.0, lambda x, y: (x, centre[at]))
    assert_identical(phi, expected_phi)
    assert_identical(steer, expected_steer)
    horizon = controller.horizon_seconds(goal_frame[at], 50, 40.0, controller.STEER_HORIZON_MIN)
    for ours, expected in zip((point_x, point_y, reach_x, reach_y),
                              (px[at] + vx[at] * horizon, py[at] + vy[at] * horizon, vx[at] * horizon,
                               vy[at] * horizon)):
        assert_identical(ours, expected)


def test_advance_equals_forces_accelerations_and_integration():
    rng = np.random.default_rng(2)
    shape = (3, 8)
    px, py, heading = rng.uniform(0, 400, shape), rng.uniform(-30, 0, shape), rng.uniform(-4, 4, shape)
    vx, vy, yaw_rate = rng.normal(0, 20, shape), rng.normal(0, 1, shape), rng.normal(0, 0.3, shape)
    vx[0, 0] = vy[0, 0] = 0.0                              # |u| = 0: the slip guard
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    env_fx, env_fy, env_torque = (rng.normal(0, 2e3, shape) for _ in range(3))
    axle, wheel_radius = rng.uniform(0.5, 3, 8), rng.choice([0.19, 0.5], 8)
    cornering, max_slip = rng.uniform(1e4, 1e5, 8), rng.uniform(0.05, 0.2, 8)
    mass, inertia = rng.uniform(800, 3e4, 8), rng.uniform(1e3, 1e5, 8)
    sim_start = rng.choice([10, 20], shape)
    recorded = rng.normal(0, 2, (3, 8))
    worlds, bodies = entries(rng, *shape)
    count = len(worlds)
    torque, steer = rng.uniform(-3260, 3260, count), rng.uniform(-0.616, 0.616, count)
    phi = rng.normal(0, 1, count)
    cos_s, sin_s = np.cos(steer), np.sin(steer)
    state = [a.copy() for a in (px, py, vx, vy, heading, yaw_rate)]
    outputs = [np.full(shape, 7.0) for _ in range(6)]       # ax, ay, α, T, δ, φ
    kernels.advance(worlds, bodies, *state, cos_h, sin_h, env_fx, env_fy, env_torque, sim_start, torque, steer,
                    phi, cos_s, sin_s, axle, wheel_radius, cornering, max_slip, mass, inertia, recorded, 20, 0.04,
                    *outputs)
    at = (worlds, bodies)
    tyre = dynamics.fwd_car_forces(cos_h[at], sin_h[at], vx[at], vy[at], yaw_rate[at], torque, steer, cos_s, sin_s,
                                   axle[bodies], wheel_radius[bodies], cornering[bodies], max_slip[bodies])
    ax, ay, alpha = dynamics.accelerations(env_fx[at], env_fy[at], env_torque[at], *tyre, mass[bodies],
                                           inertia[bodies])
    first = sim_start[at] == 20
    assert first.any() and not first.all()
    ax, ay, alpha = (np.where(first, recorded[k, bodies], value) for k, value in enumerate((ax, ay, alpha)))
    new = dynamics.integrate(px[at], py[at], vx[at], vy[at], heading[at], yaw_rate[at], ax, ay, alpha, 0.04)
    controls = (np.where(first, np.nan, torque), np.where(first, np.nan, steer), phi)
    for array, value in zip(state + outputs, (*new, ax, ay, alpha, *controls)):
        assert_identical(array[at], value)
    untouched = np.ones(shape, dtype=bool)
    untouched[at] = False
    for array, before in zip(state + outputs, [px, py, vx, vy, heading, yaw_rate] + [np.full(shape, 7.0)] * 6):
        assert_identical(array[untouched], before[untouched])


def traffic(rng, worlds, bodies):
    """Positions (m), heading cos/sin and box halves of crowded three-lane traffic: many contact candidates."""
    px = rng.uniform(0, 150, (worlds, bodies))
    py = rng.choice([-2.0, -5.75, -9.5], (worlds, bodies)) + rng.normal(0, 0.8, (worlds, bodies))
    heading = rng.normal(0, 0.1, (worlds, bodies)) + rng.choice([0.0, np.pi], (worlds, bodies))
    half_length, half_width = rng.uniform(2, 8, bodies), rng.uniform(0.8, 1.3, bodies)
    return px, py, np.cos(heading), np.sin(heading), half_length, half_width


def reach2_of(half_length, half_width):
    """(N, N) squared sums of the half diagonals (m²), as ``BodyGeometry``."""
    half_diagonal = np.hypot(half_length, half_width)
    return (half_diagonal[:, None] + half_diagonal[None, :]) ** 2


def numpy_pairs(px, py, cos_h, sin_h, present, moving, half_length, half_width, half_width_sum2, reach2):
    """The numpy formulas of the pair scan: headways over (N_j, B, N_i) pair arrays and the (b, i, j) contact
    candidates (conditions 1 and 2), sorted by world, i, j."""
    dx = px.T[:, :, None] - px
    dy = py.T[:, :, None] - py
    distance2 = dx * dx
    distance2 += dy * dy
    pair = present.T[:, :, None] & present
    headway = contacts.distance_headway(dx, dy, distance2, cos_h, sin_h, half_width_sum2[:, None, :], pair)
    linked = pair & moving.T[:, :, None] & moving & ~np.eye(px.shape[1], dtype=bool)[:, None, :]
    ex, ey = contacts.world_extents(cos_h, sin_h, half_length, half_width)
    near = contacts.bounds_near(-dx, -dy, (ex, ey), (ex.T[:, :, None], ey.T[:, :, None]))
    j, b, i = np.nonzero((distance2 <= reach2[:, None, :]) & linked & near)
    order = np.lexsort((j, i, b))
    return headway, b[order], i[order], j[order]


@pytest.mark.parametrize("nan_position", [False, True])
def test_pair_scan_equals_headway_and_candidate_formulas(nan_position):
    rng = np.random.default_rng(3)
    px, py, cos_h, sin_h, half_length, half_width = traffic(rng, 4, 30)
    present = rng.random(px.shape) < 0.9
    moving = present & (rng.random(px.shape) < 0.9)
    if nan_position:
        px[2, 4] = np.nan                                  # NaN spreads into every headway of world 2
    half_width_sum2 = (half_width[:, None] + half_width[None, :]) ** 2
    args = (px, py, cos_h, sin_h, present, moving, half_length, half_width, half_width_sum2,
            reach2_of(half_length, half_width))
    headway, *pairs = kernels.headways_and_contact_pairs(*args, contacts.HEADWAY_CAP, contacts.BOUNDS_SLACK)
    expected_headway, *expected_pairs = numpy_pairs(*args)
    assert_identical(headway, expected_headway)
    assert len(expected_pairs[0]) > 10
    for ours, expected in zip(pairs, expected_pairs):
        np.testing.assert_array_equal(ours, expected)


def test_entry_pairs_equal_the_pair_array_formulas():
    rng = np.random.default_rng(7)
    px, py, cos_h, sin_h, half_length, half_width = traffic(rng, 5, 25)
    moving = rng.random(px.shape) < 0.85
    worlds, bodies = entries(rng, *px.shape)
    reach2 = reach2_of(half_length, half_width)
    m, j = kernels.entry_contact_pairs(px, py, cos_h, sin_h, moving, worlds, bodies, half_length, half_width, reach2,
                                       contacts.BOUNDS_SLACK)
    dx = px.T[:, worlds] - px[worlds, bodies]                  # (N_j, M), as entry_forces computed them
    dy = py.T[:, worlds] - py[worlds, bodies]
    distance2 = dx * dx
    distance2 += dy * dy
    distinct = ~np.eye(px.shape[1], dtype=bool)
    linked = moving.T[:, worlds] & moving[worlds, bodies] & distinct[:, bodies]
    ex, ey = contacts.world_extents(cos_h, sin_h, half_length, half_width)
    near = contacts.bounds_near(-dx, -dy, (ex[worlds, bodies], ey[worlds, bodies]), (ex.T[:, worlds], ey.T[:, worlds]))
    expected_j, expected_m = np.nonzero((distance2 <= reach2[:, bodies]) & linked & near)
    order = np.lexsort((expected_j, expected_m))
    assert len(order) > 10
    np.testing.assert_array_equal(m, expected_m[order])
    np.testing.assert_array_equal(j, expected_j[order])


def test_replayed_pairs_equal_the_sweep_formulas():
    rng = np.random.default_rng(8)
    px, py, cos_h, sin_h, half_length, half_width = traffic(rng, 1, 60)
    x, y, c, s, hl, hw = px[0, :20], py[0, :20], cos_h[0, :20], sin_h[0, :20], half_length[:20], half_width[:20]
    r_px, r_py, r_cos, r_sin = px[0, 20:], py[0, 20:], cos_h[0, 20:], sin_h[0, 20:]
    r_hl, r_hw = half_length[20:], half_width[20:]
    r_px[:4] = x[:4] + 1.0                                     # contacts for sure, and equal x for the stable order
    r_px[4] = r_px[5]
    hd, r_hd = np.hypot(hl, hw), np.hypot(r_hl, r_hw)
    mine, r_moving = rng.random(20) < 0.9, rng.random(40) < 0.9
    order = np.argsort(r_px, kind="stable")
    window = hd.max() + r_hd.max() + 1e-6
    m, k = kernels.replayed_contact_pairs(x, y, c, s, hl, hw, hd, mine, order, r_px, r_py, r_cos, r_sin, r_moving,
                                          r_hl, r_hw, r_hd, window, contacts.BOUNDS_SLACK)
    xs = r_px[order]                                           # the numpy sweep of entry_forces
    lo = np.searchsorted(xs, x - window, side="left")
    counts = np.where(mine, np.searchsorted(xs, x + window, side="right") - lo, 0)
    expected_m = np.repeat(np.arange(20), counts)
    expected_k = order[np.repeat(lo, counts) + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)]
    dx, dy = r_px[expected_k] - x[expected_m], r_py[expected_k] - y[expected_m]
    distance2 = dx * dx
    distance2 += dy * dy
    a_ex, a_ey = contacts.world_extents(c[expected_m], s[expected_m], hl[expected_m], hw[expected_m])
    b_ex, b_ey = contacts.world_extents(r_cos[expected_k], r_sin[expected_k], r_hl[expected_k], r_hw[expected_k])
    near = contacts.bounds_near(-dx, -dy, (a_ex, a_ey), (b_ex, b_ey))
    keep = (distance2 <= (hd[expected_m] + r_hd[expected_k]) ** 2) & r_moving[expected_k] & near
    assert keep.sum() > 4
    np.testing.assert_array_equal(m, expected_m[keep])
    np.testing.assert_array_equal(k, expected_k[keep])


def test_band_containment_equals_the_interval_test():
    rng = np.random.default_rng(4)
    x_lo, x_hi = np.array([0.0, 0.0, 10.0]), np.array([400.0, 400.0, 200.0])
    y_lo, y_hi = np.array([-4.0, -8.0, -4.0]), np.array([0.0, -4.0, 0.0])
    x = np.concatenate([rng.uniform(-10, 410, 200), x_lo, x_hi, [np.nan]])
    y = np.concatenate([rng.uniform(-10, 2, 200), y_hi, y_lo, [-2.0]])
    expected = ((y >= y_lo[:, None]) & (y <= y_hi[:, None]) & (x >= x_lo[:, None]) & (x <= x_hi[:, None]))
    np.testing.assert_array_equal(kernels.band_containment(x, y, x_lo, x_hi, y_lo, y_hi), expected)


def test_lane_transitions_equal_the_neighbour_formula():
    rng = np.random.default_rng(5)
    lanes, count = 7, 500
    left, right = rng.integers(-1, lanes, lanes), rng.integers(-1, lanes, lanes)
    old, new = rng.random((lanes, count)) < 0.25, rng.random((lanes, count)) < 0.25
    padded = np.concatenate([new, np.zeros((1, count), dtype=bool)])
    expected = np.any(old & padded[left], axis=0).astype(np.int64) - np.any(old & padded[right], axis=0)
    np.testing.assert_array_equal(kernels.lane_transitions(old, new, left, right), expected)


def numpy_nearest(px, py, present, columns, range_m, take):
    """The numpy neighbour search: masked squared distances, then ``take`` rounds of argmin."""
    position = np.where(present, np.stack([px, py]), np.nan)
    dx, dy = position[:, None, :] - np.stack([px, py])[:, columns, None]
    distance2 = dx * dx + dy * dy
    key = np.where(distance2 <= range_m * range_m, distance2, np.inf)
    rows = np.arange(len(columns))
    key[rows, columns] = np.inf
    nearest, seen = np.empty((len(columns), take), dtype=np.int64), np.empty((len(columns), take), dtype=bool)
    for k in range(take):
        nearest[:, k] = column = np.argmin(key, axis=1)
        seen[:, k] = key[rows, column] < np.inf
        key[rows, column] = np.inf
    return nearest, seen


def test_nearest_neighbours_equal_the_argmin_rounds():
    rng = np.random.default_rng(6)
    bodies = 40
    px, py = rng.integers(0, 60, bodies).astype(float), rng.integers(-3, 1, bodies) * 4.0   # equal distances
    px[5] = np.nan
    present = rng.random(bodies) < 0.85
    present[5] = True
    columns = np.array([0, 3, 5, 7, 39, 12, 13])
    ours = kernels.nearest_neighbours(px, py, present, columns, 25.0 * 25.0, 6)
    expected = numpy_nearest(px, py, present, columns, 25.0, 6)
    assert not expected[1].all() and expected[1].any()
    np.testing.assert_array_equal(ours[0], expected[0])
    np.testing.assert_array_equal(ours[1], expected[1])


def test_state_arrays_stay_contiguous_for_the_kernels():
    recording = resolve_recording("highd", None, None)          # the built-in recording
    world = World.from_recording(recording, recording.frame_range[0] + 1, last_frame=recording.frame_range[0] + 50)
    for derived in (world.clone(3).select([2, 0]), world.graft([0, 0], world, [0, 0], world.body_ids[:2]),
                    world.subset(world.body_ids[::2])):
        assert derived.state.real.flags.c_contiguous and derived.state.ints.flags.c_contiguous


def test_load_recorded_equals_the_masked_copies():
    rng = np.random.default_rng(5)
    real, ints = rng.normal(size=(8, 4, 6)), rng.integers(0, 3, size=(3, 4, 6))
    follow = rng.random((4, 6)) < 0.5
    values, present = rng.normal(size=(5, 6)), rng.random(6) < 0.5
    values[0, :3] = SPECIAL[4:7]
    kinematics, kinematics_from = np.array([0, 1, 2]), np.array([4, 0, 2])
    accelerations, accelerations_from, controls = np.array([3, 4]), np.array([1, 3]), np.array([6, 7])
    for with_accelerations in (True, False):
        expected_real, expected_ints = real.copy(), ints.copy()
        np.copyto(expected_real[0:3], values[kinematics_from][:, None], where=follow[None])     # views, as the
        if with_accelerations:                                                                  # World's slices
            np.copyto(expected_real[3:5], values[accelerations_from][:, None], where=follow[None])
        np.copyto(expected_real[6:8], np.nan, where=follow[None])
        np.copyto(expected_ints[1], present.astype(np.int64), where=follow)
        ours_real, ours_ints = real.copy(), ints.copy()
        kernels.load_recorded(ours_real, ours_ints, follow, values, present, kinematics, kinematics_from,
                              accelerations, accelerations_from, controls, 1, with_accelerations)
        assert_identical(ours_real, expected_real)
        np.testing.assert_array_equal(ours_ints, expected_ints)


def test_accumulate_outcomes_equals_the_masked_maxima():
    rng = np.random.default_rng(6)
    real, ints = rng.normal(0, 2e3, size=(6, 5, 7)), np.zeros((4, 5, 7), dtype=np.int64)
    real[0, 0, :] = SPECIAL[3:]
    real[2, 1, :] = SPECIAL[:7]
    real[4, 2, :] = SPECIAL[2:9]
    ints[2] = rng.integers(98, 103, size=(5, 7))                          # the outcome starts around frame 100
    ints[1] = rng.integers(-3, 3, size=(5, 7))
    transition = rng.integers(-1, 2, size=(5, 7))
    expected_real, expected_ints = real.copy(), ints.copy()
    expected_ints[0] = transition
    expected_ints[1] += np.where(100 >= ints[2], transition, 0)
    after = 100 > ints[2]
    expected_real[3] = np.where(after, np.maximum(real[3], np.hypot(real[0], real[1])), real[3])
    expected_real[5] = np.where(after, np.maximum(real[5], real[4]), real[5])
    kernels.accumulate_outcomes(real, ints, transition, 100, 0, 1, 2, 0, 1, 4, 3, 5)
    assert_identical(real, expected_real)
    np.testing.assert_array_equal(ints, expected_ints)

"""The fused World step (one compiled call per frame) leaves the state the step by parts leaves, bit for bit, and the
compiled contact of one pair equals the numpy contact formulas."""

from __future__ import annotations

import numpy as np
import pytest
from bitwise import assert_identical

from simcars.envs.env_data import resolve_recording
from simcars.envs.world import Action, World, WorldConfig, contacts, jit
from simcars.envs.world.contact_kernels import pair_contact
from simcars.envs.world.indices import _MAXEF, _PRESENT


def touching_pairs(rng, count):
    """Random box pairs around contact: a car-sized box A and a box O within a few metres at any heading."""
    heading_a, heading_o = rng.uniform(-np.pi, np.pi, count), rng.uniform(-np.pi, np.pi, count)
    a = (rng.normal(0, 50, count), rng.normal(0, 5, count), np.cos(heading_a), np.sin(heading_a),
         rng.uniform(1.5, 9, count), rng.uniform(0.8, 1.3, count))
    o = (a[0] + rng.normal(0, 4, count), a[1] + rng.normal(0, 2, count), np.cos(heading_o), np.sin(heading_o),
         rng.uniform(1.5, 9, count), rng.uniform(0.8, 1.3, count))
    velocities = [rng.normal(20, 8, count) for _ in range(4)]
    masses = rng.uniform(800, 20000, count), rng.uniform(800, 20000, count)
    return a, o, velocities, masses


@pytest.mark.parametrize("model, exact", [("penetration", True), ("corner", True), ("corner", False)])
def test_pair_contact_equals_the_numpy_contact(model, exact):
    a, o, (avx, avy, ovx, ovy), (a_mass, o_mass) = touching_pairs(np.random.default_rng(3), 4000)
    hit, fx, fy, tau, fault = contacts.pair_contact_forces(a, o, (avx, avy), (ovx, ovy), a_mass, o_mass, 0.04, exact,
                                                           model)
    assert 200 < hit.sum() < len(hit)                        # both outcomes are exercised
    ours = [pair_contact(tuple(float(x[p]) for x in a), tuple(float(x[p]) for x in o), avx[p], avy[p], ovx[p],
                         ovy[p], a_mass[p], o_mass[p], 0.04, exact, model == "penetration") for p in range(len(hit))]
    np.testing.assert_array_equal([c[0] for c in ours], hit)
    kept = [c for c in ours if c[0]]
    for k, expected in enumerate((fx, fy, tau)):
        assert_identical([c[k + 1] for c in kept], expected)
    np.testing.assert_array_equal([c[4] for c in kept], fault)


def crashing_world(config: WorldConfig, replayed: bool) -> World:
    """4 worlds of the built-in highD recording in which six cars get speed goals far above and below their
    leaders' (so some crash), lane goals to a neighbour lane, gap keeping for two of them and one removed in one
    world; the other cars are recorded (or replayed outside the state)."""
    recording = resolve_recording("highd", None, None)
    frame = recording.frame_range[0] + 400
    probe = World.from_recording(recording, frame, last_frame=frame + 160)
    present = probe.state.ints[_PRESENT, 0] == 1
    chosen = [int(i) for i in probe.body_ids[present][:6]]
    others = [int(i) for i in probe.body_ids if int(i) not in chosen] if replayed else None
    world = World.from_recording(recording, frame, chosen if replayed else None, last_frame=frame + 160,
                                 config=config, replayed=others).clone(4)
    lanes = world.lane_index.ids
    for k, body in enumerate(chosen):
        goals = np.array([45.0, 5.0, 30.0, 60.0]) + k
        world.do(body, Action(goals, frame + 25 * (k % 3), int(lanes[k % len(lanes)]), frame + 50), frame + 1,
                 causing=k in (1, 4))
    world.remove(chosen[5], worlds=[2])
    return world


@pytest.mark.parametrize("config, replayed", [(WorldConfig(), False), (WorldConfig(), True),
                                              (WorldConfig.reference(), False),
                                              (WorldConfig(contact_model="corner", trig_table=True), True)])
def test_fused_step_equals_the_step_by_parts(config, replayed):
    fused = crashing_world(config, replayed)
    assert fused._step_constants is not None                 # a highD map of straight bands
    parts = fused.clone()
    rng = np.random.default_rng(0)
    for step in range(150):
        torque = steer = None
        if step % 7 == 3:                                    # direct controls, NaN (the controller's) mixed in
            torque = np.where(rng.random((4, fused.num_bodies)) < 0.5, rng.normal(0, 4000, (4, fused.num_bodies)),
                              np.nan)
            steer = rng.normal(0, 0.5, fused.num_bodies)
        fused.step(torque, steer)
        parts._step_by_parts(torque, steer)
        assert fused.frame == parts.frame
        assert_identical(fused.state.real, parts.state.real)
        np.testing.assert_array_equal(fused.state.ints, parts.state.ints)
        np.testing.assert_array_equal(fused.state.lanes, parts.state.lanes)
    assert fused.state.real[_MAXEF].max() > 1e4               # contacts were resolved on the way


def test_kernels_are_validated_against_the_whole_package():
    """A kernel's cache entry names the digest of every source file of the World package, so a change to any of
    them (a kernel it calls, a constant it reads) recompiles it."""
    index = jit.kernel(lambda x: x + 1)._cache._cache_file
    assert index._source_stamp[1] == jit._package_digest()

"""Golden tests: the reference's step-by-step probes (``reference/cpp_outputs/probe_*.txt``) reproduced by the World.

Each probe lists, for one car of the synthetic scene, the recorded derived quantities at some times (``t=...``
lines) and one simulated rollout (``sim t=...`` lines). The reference works in highD's image frame (y down);
SimCARS' frame is y up, so every y component, heading, yaw rate, yaw acceleration, steering angle and steering
term is mirrored before comparing. Reference lane ids are ours − 1; reference time t ms is frame t/40 + 1.

The rollouts (worked out from the torques and steering terms of the first controlled step; the car 1 candidate is
the reference's best action printed in ``reward_learning_car1_action2_summary.txt``):
- car 1 from t0 = 12880 ms, 84 steps: speed 15 m/s @ t0 + 5 s, reference lane 5 (ours 6) @ t0;
- car 3 from t0 = 9040 ms, 84 steps: speed 24 m/s @ t0 + 2.5 s, reference lane 6 (ours 7) @ t0 — a lane change
  (cumulative lane transitions reach +1 at the end);
- car 4 from t0 = 9960 ms, 50 steps: speed 27.5 m/s @ t0 + 2.5 s, reference lane 2 (ours 3) @ t0 — the heading
  wrap-around spin of docs/deviations.md, "Heading unwrapping".

With ``WorldConfig.reference()`` every quantity agrees within 1e-6 (absolute below 1, relative above:
|ours − ref| ≤ 1e-6·max(1, |ref|)); the observed maxima are ~5e-8, the probes' own 10-digit print precision.
Traced differences: (1) the probe's ``maxEF`` on the t0 line is the value before the planner resets the running
maximum at t0 (docs/method.md, "Outcomes"), so it is compared from t0 + dt on; (2) the default config uses exact sin/cos
instead of
the reference's 360000-bin table (docs/deviations.md, "Trigonometry"), which moves car 1 and car 3 by up to ~3e-4 m over
3.4 s — the
default equals the reference config without the table exactly; (3) the default unwraps headings (the fix of
docs/deviations.md, "Heading unwrapping"),
so car 4 does not spin.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from reference_data import REFERENCE

from simcars.envs import Action, World, WorldConfig
from simcars.envs.world.recorded_window import recorded_outputs
from simcars.replay import read_highd

STEM = "scene-1-2_follows_1-2_independent"
TOLERANCE = 1e-6
_TOKEN = re.compile(r"(\w+)(?:\((\d)\))?=\s*(.*?)(?=\s+\w+(?:\(\d\))?=|\s*$)")

#: probe file → (car, t0 ms, steps, Action fields in reference units: speed, speed time ms, reference lane, lane ms)
PROBES = {
    "probe_car1_t12880.txt": (1, 12880, 84, (15.0, 17880, 5, 12880)),
    "probe_car3_lanechange.txt": (3, 9040, 84, (24.0, 11540, 6, 9040)),
    "probe_car4_wrapspike.txt": (4, 9960, 50, (27.5, 12460, 2, 9960)),
}
#: quantity → sign per component when mirroring the reference's image frame into ours
MIRROR = {"pos": (1, -1), "rot": (-1,), "vel": (1, -1), "acc": (1, -1), "angvel": (-1,), "angacc": (-1,),
          "lonvel": (1,), "envF": (1, -1), "dh": (1,), "w": (-1,), "u": (1,), "torque": (1,), "steer": (-1,),
          "angdiff": (-1,), "maxEF": (1,), "cumLT": (1,)}


def frame_of(ms: float) -> float:
    return ms / 40.0 + 1.0


def _parse_line(line: str) -> dict[str, tuple[int | None, np.ndarray]]:
    values = {}
    for name, flag, text in _TOKEN.findall(line):
        numbers = [float(v) for v in text.split() if not v[0].isalpha() or v.lstrip("-") in ("nan", "inf")]
        values[name] = (None if flag == "" else int(flag), np.array(numbers))
    return values


def parse_probe(path: Path) -> tuple[list[dict], list[dict]]:
    """(recorded lines, sim lines) of a probe file, each a dict name → (availability flag or None, values)."""
    recorded, simulated = [], []
    for line in path.read_text().splitlines():
        if line.startswith("sim "):
            simulated.append(_parse_line(line[4:]))
        elif line.startswith("t="):
            recorded.append(_parse_line(line))
    return recorded, simulated


def _mirrored(name: str, values: np.ndarray) -> np.ndarray:
    return values * np.array(MIRROR[name], dtype=np.float64)


def _error(ours: np.ndarray, reference: np.ndarray) -> float:
    """max |ours − ref| / max(1, |ref|) (NaN equal to NaN counts as 0)."""
    ours, reference = np.asarray(ours, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    both_nan = np.isnan(ours) & np.isnan(reference)
    scaled = np.abs(ours - reference) / np.maximum(1.0, np.abs(reference))
    return float(np.max(np.where(both_nan, 0.0, scaled)))


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", STEM)


def _candidate(world: World, car: int, t0: int, fields) -> None:
    speed, speed_ms, reference_lane, lane_ms = fields
    world.do(car, Action(speed, frame_of(speed_ms), reference_lane + 1, frame_of(lane_ms)), int(frame_of(t0)))


def _rollout_lines(recording, probe: str, config: WorldConfig) -> list[tuple[float, dict]]:
    """(t ms, our quantities in the reference's names, unmirrored) for t0 .. t0 + steps·dt of a probe rollout;
    the applied quantities (acc, torque, steer, angdiff) of time t come from the step that leaves t."""
    car, t0, steps, fields = PROBES[probe]
    world = World.from_recording(recording, int(frame_of(t0)), config=config)
    _candidate(world, car, t0, fields)
    column = world.column(car)
    lines = []
    for k in range(steps + 2):
        s = world.state
        value = {name: getattr(s, name)[0, column] for name in ("px", "py", "heading", "vx", "vy", "yaw_rate",
                                                                  "env_fx", "env_fy", "headway", "max_env_force",
                                                                  "lane_transitions")}
        if lines:  # the step just taken left the previous line's time: its applied quantities
            applied = {name: getattr(s, name)[0, column] for name in ("ax", "ay", "torque", "steer", "steer_term")}
            lines[-1][1].update(acc=[applied["ax"], applied["ay"]], torque=[applied["torque"]],
                                steer=[applied["steer"]], angdiff=[applied["steer_term"]])
        if k <= steps:
            lines.append(((world.frame - 1) * 40.0, {
                "pos": [value["px"], value["py"]], "rot": [value["heading"]], "vel": [value["vx"], value["vy"]],
                "w": [value["yaw_rate"]], "u": [float(world.longitudinal_speeds[0, column])],
                "envF": [value["env_fx"], value["env_fy"]], "dh": [value["headway"]],
                "maxEF": [value["max_env_force"]], "cumLT": [value["lane_transitions"]]}))
        world.step()
    return lines


def _compare_rollout(recording, probe: str, config: WorldConfig) -> dict[str, float]:
    """Max scaled error per quantity between our rollout and the probe's sim lines."""
    car, t0, steps, _ = PROBES[probe]
    _, simulated = parse_probe(REFERENCE / "cpp_outputs" / probe)
    reference = {line["t"][1][0]: line for line in simulated if line["t"][1][0] >= t0}
    ours = _rollout_lines(recording, probe, config)
    assert [t for t, _ in ours] == sorted(reference)[: len(ours)] and len(ours) == len(reference) == steps + 1
    errors: dict[str, float] = {}
    for t, quantities in ours:
        line = reference[t]
        for name, value in quantities.items():
            if name == "maxEF" and t == t0:
                continue  # printed before the planner resets the running max at t0
            flag, expected = line[name]
            if flag == 0:  # unavailable in the reference (torque/steer at t0): ours is NaN
                assert np.all(np.isnan(value)), (probe, t, name, value)
                continue
            errors[name] = max(errors.get(name, 0.0), _error(_mirrored(name, np.array(value, dtype=float)),
                                                             expected))
    return errors


@pytest.mark.parametrize("probe", sorted(PROBES))
def test_rollout_matches_reference(recording, probe):
    errors = _compare_rollout(recording, probe, WorldConfig.reference())
    assert set(errors) >= {"pos", "rot", "vel", "acc", "w", "u", "torque", "steer", "angdiff", "envF", "dh",
                           "maxEF", "cumLT"}
    assert max(errors.values()) <= TOLERANCE, errors


def test_car3_candidate_changes_lane(recording):
    lines = _rollout_lines(recording, "probe_car3_lanechange.txt", WorldConfig.reference())
    assert lines[-1][1]["cumLT"] == [1] and lines[-2][1]["cumLT"] == [0]


def test_car4_spins_only_without_unwrapping(recording):
    spinning = _rollout_lines(recording, "probe_car4_wrapspike.txt", WorldConfig.reference())
    calm = _rollout_lines(recording, "probe_car4_wrapspike.txt", WorldConfig())
    assert abs(spinning[1][1]["w"][0]) > 150.0                   # the ±2π/dt spike enters the simulation
    assert max(abs(q["rot"][0]) for _, q in spinning) > 100.0     # ... and the car spins (θ ≈ 186 rad)
    assert max(abs(q["w"][0]) for _, q in calm) < 0.1
    assert max(abs(abs(q["rot"][0]) - math.pi) for _, q in calm) < 0.01
    assert all(q["u"][0] > 24.0 for _, q in calm)


@pytest.mark.parametrize("probe", ["probe_car1_t12880.txt", "probe_car3_lanechange.txt"])
def test_default_config_differs_only_by_the_sine_table(recording, probe):
    errors = _compare_rollout(recording, probe, WorldConfig())
    assert errors["pos"] < 1e-3 and errors["cumLT"] == 0 and errors["dh"] == 0
    exact_trig = WorldConfig.reference().replace(trig_table=False)
    default, reference = (_rollout_lines(recording, probe, c) for c in (WorldConfig(), exact_trig))
    for (t, ours), (t_ref, theirs) in zip(default, reference, strict=True):
        assert t == t_ref and ours.keys() == theirs.keys()
        for name in ours:
            np.testing.assert_array_equal(ours[name], theirs[name])


@pytest.mark.parametrize("probe", sorted(PROBES))
def test_recorded_quantities_match_reference(recording, probe):
    car = PROBES[probe][0]
    recorded_lines, _ = parse_probe(REFERENCE / "cpp_outputs" / probe)
    world = World.from_recording(recording, 2, config=WorldConfig.reference())
    states = world.recorded
    column = world.column(car)
    outputs = recorded_outputs(recording, states.first_frame, states.last_frame, world.body_ids,
                               config=WorldConfig.reference())
    errors: dict[str, float] = {}
    for line in recorded_lines:
        frame = int(frame_of(line["t"][1][0]))
        row = states.row(frame)
        if row is None or not states.present[row, column]:
            assert line["pos"][0] == 0 and frame == recording.track(car).last_frame + 1
            continue
        ours = {
            "pos": [states.field("px")[row, column], states.field("py")[row, column]],
            "rot": [states.field("heading")[row, column]],
            "vel": [states.field("vx")[row, column], states.field("vy")[row, column]],
            "acc": [states.field("ax")[row, column], states.field("ay")[row, column]],
            "angvel": [states.field("yaw_rate")[row, column]],
            "angacc": [states.field("yaw_accel")[row, column]],
            "lonvel": [outputs.speed[row, column]], "envF": [outputs.env_fx[row, column], outputs.env_fy[row, column]],
            "dh": [outputs.headway[row, column]],
        }
        valid = {"vel": states.velocity_valid, "angvel": states.velocity_valid, "lonvel": states.velocity_valid,
                 "acc": states.accel_valid, "angacc": states.accel_valid}
        for name, value in ours.items():
            flag, expected = line[name]
            if name in valid:
                assert bool(valid[name][row, column]) == bool(flag), (probe, frame, name)
            if flag:
                errors[name] = max(errors.get(name, 0.0), _error(_mirrored(name, np.array(value)), expected))
    assert set(errors) == {"pos", "rot", "vel", "acc", "angvel", "angacc", "lonvel", "envF", "dh"}
    assert max(errors.values()) <= TOLERANCE, errors


def test_default_recorded_yaw_rate_has_no_wrap_spikes(recording):
    world = World.from_recording(recording, 2, config=WorldConfig.reference())
    raw = world.recorded
    unwrapped = World.from_recording(recording, 2).recorded
    column = world.column(4)
    assert np.max(np.abs(raw.field("yaw_rate")[:, column])) > 150.0
    assert np.max(np.abs(unwrapped.field("yaw_rate")[:, column])) < 0.5

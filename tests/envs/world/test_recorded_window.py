"""The recorded bodies' outputs of every frame at once (``simcars.envs.world.recorded_window``) are those a World
whose bodies all stay RECORDED reads when stepped frame by frame."""

from __future__ import annotations

import numpy as np
import pytest
from reference_data import REFERENCE, STEM

from simcars.envs.world import BodyMode, World, WorldConfig, recorded_outputs
from simcars.replay import SceneError, read_highd
from simcars.replay.builtin import builtin_scenes_dir
from simcars.replay.scenes import load_scene


def _stepped(recording, first: int, last: int, config: WorldConfig) -> dict[str, np.ndarray]:
    """speed, env_fx, env_fy, headway, transition (T, N) of a World stepped from ``first`` to ``last``."""
    world = World.from_recording(recording, first, last_frame=last, config=config)
    shape = (last - first + 1, world.num_bodies)
    out = {name: np.full(shape, np.nan) for name in ("speed", "env_fx", "env_fy", "headway")}
    out["transition"] = np.zeros(shape, dtype=np.int64)
    for row in range(shape[0]):
        if row:
            world.step()
        state, present = world.state, world.modes[0] != BodyMode.ABSENT
        for name, value in (("speed", world.longitudinal_speeds[0]), ("env_fx", state.env_fx[0]),
                            ("env_fy", state.env_fy[0]), ("headway", state.headway[0])):
            out[name][row] = np.where(present, value, np.nan)
        out["transition"][row] = np.where(present, state.last_transition[0], 0)
    out["body_ids"] = np.asarray(world.body_ids)
    return out


@pytest.mark.parametrize("source", ["reference scene", "built-in scene"])
def test_outputs_equal_a_stepped_world(source):
    if source == "reference scene":
        recording, config = read_highd(REFERENCE / "synthetic_scene", STEM), WorldConfig.reference()
    else:
        _, recording = load_scene(sorted(builtin_scenes_dir().glob("scene-*.json"))[0])
        config = WorldConfig()
    first, last = recording.frame_range
    last = min(last, first + 400)
    outputs = recorded_outputs(recording, first, last, config=config)
    stepped = _stepped(recording, first, last, config)
    assert outputs.body_ids == tuple(int(i) for i in stepped["body_ids"])
    assert (outputs.first_frame, outputs.last_frame) == (first, last)
    for name in ("speed", "env_fx", "env_fy", "headway", "transition"):
        np.testing.assert_array_equal(getattr(outputs, name), stepped[name], err_msg=name)
    assert np.any(np.abs(outputs.env_fx[np.isfinite(outputs.env_fx)]) > 0)
    if source == "built-in scene":
        assert np.any(outputs.transition != 0)             # it has lane changes
    some = list(outputs.body_ids[::5])
    kept = recorded_outputs(recording, first, last, observed_ids=some, config=config)
    assert kept.body_ids == tuple(some)
    for name in ("speed", "env_fx", "env_fy", "headway", "transition"):
        np.testing.assert_array_equal(getattr(kept, name), getattr(outputs, name)[:, ::5], err_msg=name)


def test_bad_requests_name_the_bodies():
    recording = read_highd(REFERENCE / "synthetic_scene", STEM)
    with pytest.raises(SceneError, match=r"bodies \[999\] are not recorded"):
        recorded_outputs(recording, 10, 20, observed_ids=[999])
    first, last = recording.frame_range
    with pytest.raises(SceneError, match="no track"):
        recorded_outputs(recording, last + 100, last + 200)

"""The built-in data: exactly what the generator and the scene extraction produce, and readable offline."""

from __future__ import annotations

import filecmp

from simcars.replay import read_highd, read_levelx
from simcars.replay.builtin import BUILTIN, builtin_dir, builtin_scenes_dir, regenerate
from simcars.replay.scenes import load_scene


def test_shipped_files_are_what_the_generator_makes(tmp_path):
    regenerate(tmp_path)
    for folder in [*BUILTIN, "highd_scenes"]:
        shipped = builtin_dir(folder) if folder in BUILTIN else builtin_scenes_dir()
        made = sorted(p.relative_to(tmp_path / folder) for p in (tmp_path / folder).rglob("*") if p.is_file())
        assert made == sorted(p.relative_to(shipped) for p in shipped.rglob("*") if p.is_file())
        for relative in made:
            assert filecmp.cmp(tmp_path / folder / relative, shipped / relative, shallow=False), relative


def test_builtin_recordings_load_with_maps_and_scenes():
    highd = read_highd(builtin_dir("highd"), 1)
    assert len(highd.tracks) > 100 and len(highd.road_map) == 6
    for dataset in ("ind", "exid"):
        recording = read_levelx(builtin_dir(dataset), 1)
        assert recording.meta.dataset == dataset and len(recording.road_map) > 0 and len(recording.tracks) > 10
    metas = sorted(builtin_scenes_dir().glob("scene-*.json"))
    assert len(metas) >= 3
    meta, scene = load_scene(metas[0])
    assert set(meta.agent_ids) <= set(scene.tracks)

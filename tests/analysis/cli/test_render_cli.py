"""``simcars render`` (``simcars.analysis.video``): GIF and MP4 replays of a built-in scene, the counterfactual
overlay, and bad inputs."""

from __future__ import annotations

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from simcars.analysis.cli import main
from simcars.analysis.video import OVERLAY_ALPHA, OVERLAY_ROLE, Counterfactual, video_frames
from simcars.envs.render import ROAD, ROLE_COLOURS
from simcars.envs.world.extraction import extract_actions
from simcars.replay import read_highd
from simcars.replay.builtin import builtin_dir, builtin_scenes_dir
from simcars.replay.scenes import load_scene, read_scene_meta

SCENE = builtin_scenes_dir() / "scene-1-198_follows_195-5_independent.json"
WINDOW = ["--start", "1700", "--end", "1750"]       # 2 s at 25 Hz: 51 frames
T_C = 1773                                          # vehicle 195's action 1 (braking) starts here


def test_gif_has_one_frame_per_recorded_frame(tmp_path, capsys):
    out = tmp_path / "replay.gif"
    assert main(["render", "--scene", str(SCENE), *WINDOW, "--out", str(out)]) == 0
    assert "51 video frames" in capsys.readouterr().out
    with Image.open(out) as image:
        assert image.n_frames == 51 and image.info["duration"] == 40 and image.size[0] == 1600
    assert [p.name for p in tmp_path.iterdir()] == ["replay.gif"]


def test_mp4_at_a_lower_frame_rate_stays_real_time(tmp_path):
    out = tmp_path / "replay.mp4"
    assert main(["render", "--scene", str(SCENE), "--start", str(T_C - 10), "--end", str(T_C + 40), "--fps", "10",
                 "--counterfactual", "195:1", "--quiet", "--out", str(out)]) == 0
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 21 and seconds == pytest.approx(2.1)               # every 2.5 recorded frames of 50


def test_the_counterfactual_box_is_blended_over_the_replay():
    recording = read_highd(SCENE.parent, read_scene_meta(SCENE).stem)
    blend = np.round((1 - OVERLAY_ALPHA) * np.array(ROAD) + OVERLAY_ALPHA * np.array(ROLE_COLOURS[OVERLAY_ROLE]))

    def blended_pixels(first: int, last: int, counterfactual) -> int:
        """Pixels of the last frame where the counterfactual box lies over bare road."""
        *_, image = video_frames(recording, first, last, fps=1, counterfactual=counterfactual)
        return int(np.all(image == blend.astype(np.uint8), axis=-1).sum())

    braking = Counterfactual(195, 1)
    assert blended_pixels(T_C + 50, T_C + 75, None) == 0
    assert blended_pixels(T_C - 25, T_C, braking) == 0          # at t_c both worlds still agree: C's own box
    assert blended_pixels(T_C + 50, T_C + 75, braking) > 20     # its world ran from t_c: C is ahead by now


@pytest.mark.parametrize("arguments, message", [
    (["--scene", str(SCENE), *WINDOW, "--counterfactual", "99999:1"], "has no track 99999"),
    (["--scene", str(SCENE), *WINDOW, "--counterfactual", "195:9"], "got action 9"),
    (["--scene", str(SCENE), *WINDOW, "--counterfactual", "195"], "--counterfactual must be CAUSE_ID:ACTION_INDEX"),
    (["--scene", str(SCENE), "--start", "1", "--end", "50"], "frames 1..50 are not a window of recording 1"),
    (["--recording", f"{builtin_dir('highd')}:1", "--start", "5000", "--end", "5050"], "no track in frames 5000..5050"),
    (["--recording", f"{builtin_dir('highd')}:1", "--start", "2990", "--end", "3100"], "are not a window"),
    (["--scene", str(SCENE), *WINDOW, "--fps", "0"], "fps must be a positive number"),
    ([*WINDOW], "give exactly one of --scene META_JSON or --recording DIR:ID"),
])
def test_bad_input_is_one_error_line(tmp_path, capsys, arguments, message):
    assert main(["render", *arguments, "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("simcars: error: ") and message in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def test_an_unknown_video_suffix_is_refused(tmp_path, capsys):
    assert main(["render", "--scene", str(SCENE), *WINDOW, "--out", str(tmp_path / "x.avi")]) == 2
    assert "must end in .gif or .mp4" in capsys.readouterr().err


def test_counterfactual_after_the_window_is_refused(tmp_path, capsys):
    _, recording = load_scene(SCENE)
    start = extract_actions(recording, 195)[1].start_frame
    assert start > 1720
    assert main(["render", "--scene", str(SCENE), "--start", "1700", "--end", "1720", "--counterfactual", "195:1",
                 "--out", str(tmp_path / "x.gif")]) == 2
    assert f"starts at frame {start}, after the window's last frame 1720" in capsys.readouterr().err


def test_a_recording_window_and_an_mp4_without_imageio_ffmpeg_written_as_a_gif(tmp_path, monkeypatch, capsys):
    from simcars.analysis import video

    monkeypatch.setattr(video, "_ffmpeg", lambda: None)
    out = tmp_path / "window.mp4"
    assert main(["render", "--recording", f"{builtin_dir('highd')}:1", "--start", "100", "--end", "150", "--fps", "5",
                 "--out", str(out)]) == 0
    assert "-> " + str(out.with_suffix(".gif")) in capsys.readouterr().out
    with Image.open(out.with_suffix(".gif")) as image:
        assert image.n_frames == 11 and image.info["duration"] == 200
    assert not out.exists()

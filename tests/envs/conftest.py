"""Fixtures shared by the environment tests."""

from __future__ import annotations

import pytest

from simcars.replay import write_highd
from simcars.replay.synthetic import generate


@pytest.fixture(scope="module")
def two_recordings(tmp_path_factory):
    """A folder of two short generated highD recordings, ids 3 and 4."""
    folder = tmp_path_factory.mktemp("highd")
    for recording_id, seed in ((3, 11), (4, 12)):
        write_highd(generate("highd", 30.0, seed, recording_id=recording_id).recording, folder)
    return folder

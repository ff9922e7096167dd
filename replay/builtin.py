"""The built-in synthetic recordings shipped with the package, so everything runs offline.

They were made by ``simcars generate`` and ``simcars scenes`` with the seeds in ``BUILTIN``
(``python -m simcars.replay.builtin`` regenerates them; a test checks that the shipped files are exactly what the
generator produces). The CSV files ship gzip-compressed (``NN_tracks.csv.gz``), which every reader accepts.
"""

from __future__ import annotations

import argparse
import gzip
import shutil
from importlib import resources
from pathlib import Path

from .atomic import atomic_paths
from .errors import ConfigError

#: dataset → (seconds, seed) of the shipped recording (recording id 1).
BUILTIN = {"highd": (120.0, 7), "ind": (60.0, 7), "exid": (60.0, 7)}


def builtin_dir(dataset: str) -> Path:
    """Directory of the built-in recording of ``dataset`` (``highd``, ``ind`` or ``exid``)."""
    if dataset not in BUILTIN:
        raise ConfigError(f"no built-in data for dataset {dataset!r}; available: {sorted(BUILTIN)}")
    return Path(str(resources.files("simcars.replay") / "data" / dataset))


def builtin_scenes_dir() -> Path:
    """Directory of the convoy scenes extracted from the built-in highD recording."""
    return Path(str(resources.files("simcars.replay") / "data" / "highd_scenes"))


def regenerate(root: Path) -> None:
    """Write every built-in recording (and the highD scenes) under ``root`` (the package's data folder)."""
    from .scenes import extract_directory
    from .synthetic import generate, write_generated

    for folder in [*BUILTIN, "highd_scenes"]:
        shutil.rmtree(root / folder, ignore_errors=True)
    for dataset, (seconds, seed) in BUILTIN.items():
        write_generated(generate(dataset, seconds=seconds, seed=seed), root / dataset, recording_id=1)
    extract_directory(root / "highd", root / "highd_scenes")
    for path in sorted(root.rglob("*.csv")):
        _compress(path)


def _compress(path: Path) -> None:
    """Replace ``path`` by ``path.gz``, byte-reproducibly (no file name or time stamp in the gzip header)."""
    with atomic_paths(path.with_name(path.name + ".gz")) as (temp,):
        with open(temp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", filename="", mtime=0) as packed:
            packed.write(path.read_bytes())
    path.unlink()

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Regenerate the built-in synthetic data.")
    parser.add_argument("--root", type=Path, default=Path(__file__).parent / "data")
    regenerate(parser.parse_args().root)

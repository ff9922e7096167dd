"""What made an output folder (``simcars-run.json``), and the checks before a run writes anything."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from simcars.replay import ConfigError

from .protocol import FAILURES_FILE, RUN_FILE, RunSettings, SceneTask, document_text


def check_outputs_apart(tasks: Sequence[SceneTask], settings: RunSettings) -> None:
    """ConfigError if an output of ``tasks`` (a result JSON or the folder's record) would be one of their input
    scene meta JSONs, as with ``--scenes DIR --out DIR``: whatever ``force`` says, inputs are never replaced."""
    inputs = {Path(task.meta_path).resolve(): task for task in tasks if task.meta_path is not None}
    for twin, threshold, folder in settings.output_folders():
        outputs = [settings.output_path(task.name, twin, threshold) for task in tasks] + [folder / RUN_FILE]
        for output in outputs:
            if output.resolve() in inputs:
                raise ConfigError(f"--out {settings.out_dir}: the result {output} would replace the input scene "
                                  f"meta {inputs[output.resolve()].meta_path}; choose another --out")


def check_records(tasks: Sequence[SceneTask], settings: RunSettings) -> list[tuple[Path, dict]]:
    """(path, record) of the ``simcars-run.json`` files to write before the run: every output folder's
    ``settings.made_by`` object, unless the folder already records the same. ConfigError, saying what differs and
    that ``--force`` recomputes, when a folder records other settings (or none, or an unreadable record, while it
    holds an output of ``tasks``) and ``settings.force`` is off; ConfigError too, ``force`` or not, when a new
    record would describe results of other scenes already in the folder that were made otherwise."""
    if settings.made_by is None:
        return []
    records = []
    for twin, threshold, folder in settings.output_folders():
        record = json.loads(document_text(settings.made_by(twin, threshold)))
        path = folder / RUN_FILE
        outputs = [settings.output_path(t.name, twin, threshold) for t in tasks]
        difference = _record_difference(path, record, outputs)
        if difference is None:
            continue
        if difference and not settings.force:
            raise ConfigError(f"{folder} holds results made with other settings ({difference}); --force "
                              f"recomputes them, or choose another --out")
        others = _other_results(folder, outputs)
        if others:
            raise ConfigError(f"{folder} holds {len(others)} result(s) of scenes this run does not analyse (e.g. "
                              f"{others[0].name}) that no record or another record describes; the new record would "
                              f"claim them: choose another --out or move them away")
        records.append((path, record))
    return records


def _other_results(folder: Path, outputs: Sequence[Path]) -> list[Path]:
    """The per-scene result JSONs in ``folder`` (a ``scene_id`` field) that are not among ``outputs``."""
    ours = {p.resolve() for p in outputs}
    found = []
    for candidate in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        if candidate.name in (RUN_FILE, FAILURES_FILE) or candidate.resolve() in ours:
            continue
        try:
            document = json.loads(candidate.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(document, dict) and "scene_id" in document:
            found.append(candidate)
    return found


def _record_difference(path: Path, record: dict, outputs: Sequence[Path]) -> str | None:
    """None if ``path`` records ``record``; "" if it records nothing and no ``outputs`` exist (a new folder); else
    what differs, as text."""
    if not path.exists():
        found = [p for p in outputs if p.exists()]
        return f"{found[0].name} is there but no {RUN_FILE} records what made it" if found else ""
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        return f"{path.name} unreadable: {error}"
    if stored == record:
        return None
    ours, theirs = _flat(record), _flat(stored if isinstance(stored, dict) else {"": stored})
    changed = [key for key in dict.fromkeys([*theirs, *ours]) if ours.get(key, "absent") != theirs.get(key, "absent")]
    shown = "; ".join(f"{key}: {_shown(theirs.get(key, 'absent'))} there, {_shown(ours.get(key, 'absent'))} now"
                      for key in changed[:4])
    return shown + (f"; and {len(changed) - 4} more" if len(changed) > 4 else "")


def _flat(document: dict, prefix: str = "") -> dict[str, object]:
    """``{"a": {"b": 1}}`` as ``{"a.b": 1}``."""
    out: dict[str, object] = {}
    for key, value in document.items():
        name = f"{prefix}{key}"
        out.update(_flat(value, f"{name}.") if isinstance(value, dict) else {name: value})
    return out


def _shown(value: object) -> str:
    return value if isinstance(value, str) else json.dumps(value)

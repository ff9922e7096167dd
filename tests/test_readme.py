"""README's Python examples run as written, each block on its own (blocks marked ``python no-run`` need the real
datasets)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_examples_run_each_on_its_own():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) >= 2
    namespaces = []
    for block in blocks:
        namespace: dict = {}                                   # a fresh one: a reader may copy any block alone
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102 - our own documentation
        namespaces.append(namespace)
    world = next(n for n in namespaces if "plan" in n)
    assert world["plan"].best is not None and world["outcome"].final_speed.shape[0] == 2

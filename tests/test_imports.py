"""What importing odv pulls in: the blocks without MuJoCo, nothing without matplotlib or
python-control (each import in a fresh interpreter)."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("control", "matplotlib", "scipy.signal")


@pytest.mark.parametrize(("module", "forbidden"), [
    ("odv.spatial", (*HEAVY, "mujoco")),
    ("odv.estimation", (*HEAVY, "mujoco")),
    ("odv.virtual", (*HEAVY, "mujoco")),
    ("odv.control", (*HEAVY, "mujoco")),
    ("odv.cycle", HEAVY),  # MuJoCo is the robot model library here
])
def test_import_pulls_in_no_heavy_module(module, forbidden):
    code = (f"import sys, {module}\n"
            f"bad = [m for m in {forbidden!r} if m in sys.modules]\n"
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"{module} imports {out}"


def test_the_experiments_share_only_public_names():
    """One study module using another's helpers imports them by their public names (a
    private name is free to change under its module's callers)."""
    import ast
    from pathlib import Path

    import odv.experiments

    private = []
    for f in sorted(Path(odv.experiments.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                    "odv.experiments"):
                private += [f"{f.name}: {node.module}.{a.name}" for a in node.names
                            if a.name.startswith("_")]
    assert not private

"""The package as a whole: light import, one-way imports."""

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "vsvision"


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            out.add(("." * node.level) + mod)
    return out


def test_import_is_light():
    code = ("import sys, vsvision; print(sorted(m for m in ('cv2', 'pybullet', 'matplotlib', "
            "'scipy', 'dask', 'pydantic') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert out.strip() == "[]"


def test_only_the_plant_imports_pybullet():
    users = {p.relative_to(PKG).as_posix() for p in PKG.rglob("*.py")
             if any(m.split(".")[0] == "pybullet" for m in imported_modules(p))}
    # the PyBullet world and its render helper, both in the plant subpackage
    assert users == {"plant/pybullet_world.py", "plant/render_helper.py"}


def test_core_never_imports_experiment_cli_or_plotting():
    for sub in ("vision", "control", "reference"):
        for p in (PKG / sub).rglob("*.py"):
            mods = imported_modules(p)
            bad = [m for m in mods if any(k in m for k in ("experiment", "studies", "cli",
                                                           "matplotlib", "dask", "plant"))]
            assert not bad, (p, bad)

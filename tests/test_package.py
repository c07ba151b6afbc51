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
    # one module imports it, quietly; the world and its render helper use it from there
    assert users == {"plant/_pybullet.py"}


#: The layer map: a module may import from a lower layer or its own package, never from a
#: higher layer or a sibling package of its own layer. ``vsvision/__init__.py`` is the public
#: API (it gives every layer's names, lazily) and ``__main__`` runs the CLI.
LAYERS = {
    "core": 0,          # errors, io, config, resources, geometry, _se3, _jit, camera, target…
    "files": 1,
    "control": 2, "vision": 2,
    "reference": 3, "plant": 3, "calib": 3,
    "servo": 4,
    "studies": 5,
    "app": 6,
    "cli": 7,
    "api": 8, "__main__": 9,
}
#: Imports that break the map today, each with its reason; remove them one by one.
KNOWN_VIOLATIONS: set[tuple[str, str]] = set()


def _layer(module: str) -> tuple[str, int]:
    """(package, rank) of ``vsvision.x.y``."""
    parts = module.split(".")
    if len(parts) == 1:
        return "api", LAYERS["api"]
    top = parts[1]
    if top in LAYERS:
        return top, LAYERS[top]
    return "core", LAYERS["core"]


def _targets(path: Path) -> set[str]:
    """The vsvision modules ``path`` imports (relative imports resolved; ``from pkg import
    mod`` is the module pkg.mod)."""
    rel = path.relative_to(PKG.parent).with_suffix("")
    mod = ".".join(rel.parts)
    pkg = mod[: -len(".__init__")] if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("vsvision"):
                continue
            for a in node.names:
                sub = PKG.parent.joinpath(*target.split("."), a.name)
                out.add(f"{target}.{a.name}" if sub.with_suffix(".py").exists()
                        or sub.is_dir() else target)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("vsvision"))
    return out


def layer_violations() -> set[tuple[str, str]]:
    """Every (importing module, imported module) pair that breaks :data:`LAYERS`."""
    bad = set()
    for p in PKG.rglob("*.py"):
        rel = ".".join(p.relative_to(PKG.parent).with_suffix("").parts)
        src = rel.removesuffix(".__init__")
        src_pkg, src_rank = _layer(src)
        if src == "vsvision.__main__":
            src_pkg, src_rank = "__main__", LAYERS["__main__"]
        for t in _targets(p):
            t_pkg, t_rank = _layer(t)
            if t_pkg != src_pkg and t_rank >= src_rank:
                bad.add((src, t))
    return bad


def test_the_layer_map_holds():
    """core ← files ← {control, vision} ← {reference, plant, calib} ← servo ← studies ← app
    ← cli; nothing imports upward or sideways (beyond the listed, shrinking exceptions)."""
    assert layer_violations() == KNOWN_VIOLATIONS


def test_core_never_imports_plotting_or_the_simulator():
    for sub in ("vision", "control", "reference"):
        for p in (PKG / sub).rglob("*.py"):
            mods = imported_modules(p)
            bad = [m for m in mods if any(k in m for k in ("servo", "studies", "app", "cli",
                                                           "matplotlib", "dask", "pybullet",
                                                           "plant"))]
            assert not bad, (p, bad)


def test_pybullet_prints_no_banner():
    """PyBullet's build-time banner (printed from C on stdout) never reaches the user."""
    code = ("from vsvision.servo.setup import load_setup; import numpy as np; "
            "w = load_setup('helix').make_world(np.random.default_rng(0)); w.close(); "
            "print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout == "ok\n" and r.stderr == ""

"""The import direction of DESIGN.md, checked two ways: import-linter's contracts in
pyproject.toml, and a direct scan of every module's imports (which also catches imports made
inside functions)."""
import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {  # package -> first-party packages it may import
    "core": {"core"},
    "hardware": {"hardware", "core"},
    "plugins": {"plugins", "core"},
    "sessions": {"sessions", "plugins", "hardware", "core", "resources"},
    "console": {"console", "sessions", "plugins", "hardware", "core", "resources"},
}
FIRST_PARTY = set(ALLOWED) | {"resources"}
QT = {"PySide6", "pyqtgraph", "shiboken6"}
NOT_IN_CORE = QT | {"h5py", "serial", "matplotlib", "pickle", "tomllib", "socket"}


def imports_of(path: Path):
    tree = ast.parse(path.read_text("utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0], node.lineno


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_imports_point_one_way(package):
    bad = []
    for path in (ROOT / package).rglob("*.py"):
        for name, line in imports_of(path):
            rel = f"{path.relative_to(ROOT)}:{line} imports {name}"
            if name in FIRST_PARTY and name not in ALLOWED[package]:
                bad.append(rel)
            if package != "console" and name in QT:
                bad.append(rel)
            if package == "core" and name in NOT_IN_CORE:
                bad.append(rel)
    assert not bad, "imports against DESIGN.md:\n" + "\n".join(bad)


def test_every_numba_kernel_releases_the_gil():
    missing = []
    for pkg in ALLOWED:
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text("utf-8"))):
                if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) == "njit":
                    kw = {k.arg: getattr(k.value, "value", None) for k in node.keywords}
                    if kw.get("nogil") is not True or kw.get("cache") is not True:
                        missing.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not missing, "njit without nogil=True, cache=True: " + ", ".join(missing)


def test_import_linter_contracts_hold():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.skip("import-linter is not installed (pip install -e .[test])")
    res = subprocess.run([exe, str(ROOT / "pyproject.toml")], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout and "3 kept" in res.stdout

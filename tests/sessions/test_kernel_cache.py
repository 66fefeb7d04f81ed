"""Stale compiled kernels are deleted when a kernel source changes, and only then."""
from __future__ import annotations

from sessions.kernel_cache import STAMP, clear_stale_kernels


def tree(tmp_path):
    for package in ("core", "plugins"):
        (tmp_path / package / "__pycache__").mkdir(parents=True)
        (tmp_path / package / "a.py").write_text("x = 1\n")
    return tmp_path


def cached(root):
    """Cache files as numba names them: the caller's index and data, in its __pycache__."""
    files = [root / "core" / "__pycache__" / "a.f-10.py311.nbi",
             root / "core" / "__pycache__" / "a.f-10.py311.1.nbc",
             root / "plugins" / "__pycache__" / "a.g-3.py311.nbi"]
    for f in files:
        f.write_bytes(b"compiled")
    return files


def test_a_changed_source_deletes_the_cached_kernels_of_every_kernel_package(tmp_path):
    root = tree(tmp_path)
    files = cached(root)
    assert clear_stale_kernels(root) == 3  # no digest yet: nothing vouches for the cache
    assert not any(f.exists() for f in files) and (root / "core" / "__pycache__" / STAMP).exists()
    files = cached(root)  # compiled again from these sources
    assert clear_stale_kernels(root) == 0 and all(f.exists() for f in files)
    (root / "core" / "a.py").write_text("x = 2\n")  # an inlined callee changes (a git pull)
    assert clear_stale_kernels(root) == 3 and not any(f.exists() for f in files)
    (root / "core" / "b.py").write_text("y = 1\n")  # a new module counts too
    files = cached(root)
    assert clear_stale_kernels(root) == 3


def test_a_tree_that_cannot_be_written_is_left_alone(tmp_path):
    root = tree(tmp_path)
    (root / "core" / "__pycache__").rmdir()
    (root / "core" / "__pycache__").write_text("not a folder")  # the stamp cannot be written
    assert clear_stale_kernels(root) == 0

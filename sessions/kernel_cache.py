"""Compiled numba kernels that are out of date are thrown away before they are used.

numba's on-disk cache (``cache=True``) keys a compiled function on its own source file only.
Our kernels inline functions of other modules (``core/random.py``, ``core/model.py``,
``core/rollout.py``, ...), so after a ``git pull`` that changes only such a module, an editable
install would go on running the *old* machine code: slower, or with the old numerics. This
module keeps a digest of every kernel source beside the cache and, when it differs, deletes the
cache files of those packages, so that numba compiles afresh. A wheel upgrade rewrites every
file and never needs it; a read-only install has no cache of ours to go stale.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

#: Packages whose modules define or inline numba kernels.
KERNEL_PACKAGES = ("core", "plugins")
#: The digest file, in the first package's ``__pycache__``.
STAMP = "numba-kernels.sha256"


def source_digest(root: Path) -> str:
    """SHA-256 of every kernel package's Python sources under ``root`` and numba's version."""
    h = hashlib.sha256(numba.__version__.encode())
    for package in KERNEL_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def clear_stale_kernels(root: Path | None = None) -> int:
    """Delete the numba cache files (``*.nbi``, ``*.nbc``) of the kernel packages under
    ``root`` (default: this installation) when their sources changed since the digest was
    written, then write the new digest. Returns how many files were deleted. A folder that
    cannot be written is left alone (numba then caches elsewhere or not at all)."""
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    stamp = root / KERNEL_PACKAGES[0] / "__pycache__" / STAMP
    try:
        digest = source_digest(root)
        if stamp.exists() and stamp.read_text() == digest:
            return 0
        stale = [p for package in KERNEL_PACKAGES for pattern in ("*.nbi", "*.nbc")
                 for p in (root / package).rglob(f"__pycache__/{pattern}")]
        for path in stale:
            path.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        part = stamp.with_name(f"{STAMP}.{os.getpid()}")  # a kill never leaves half a digest
        part.write_text(digest)
        os.replace(part, stamp)
        return len(stale)
    except OSError:
        return 0

"""Writing fitted models as preset files (the format of resources/models/*.toml) with provenance.

A fitted preset has the tables every preset has ([preset], [params], [initial], [sensor]) and a
[fit] table that :func:`sessions.resources.load_preset` ignores: the objectives of the chosen
parameters (mean and SD over the verification seeds), the data it was fitted to (file name and
a digest of the prepared arrays), the NSGA-II settings and the seed; for a population mean
model, its members. The file is read back with :func:`sessions.resources.load_preset` before
this function returns, so a preset that would not load is never left behind.
"""
from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np
import tomli_w

from core.errors import ConfigError
from core.model import W_HAT_0_KAMBOJ
from sessions.fit.objective import NAMES, OBJECTIVES


def _software_version() -> str:
    from sessions.simulate import software_version

    return software_version()


def preset_document(name: str, params, *, description: str, provenance: str, a: float = 10.0,
                    dt: float = 0.01, w_hat0=W_HAT_0_KAMBOJ, initial: dict | None = None,
                    fit_table: dict | None = None) -> dict:
    """The TOML mapping of a preset; its ``[initial]`` table is ``initial`` where given (e.g. a
    misaligned start, :meth:`core.presets.InitialEstimate.as_table`), else ``w_hat = w_hat0``."""
    doc = {
        "preset": {"name": name, "description": description, "provenance": provenance},
        "params": {**{k: float(v) for k, v in zip(NAMES, params)}, "a": float(a), "dt": float(dt)},
        "initial": initial or {"w_hat": np.asarray(w_hat0, dtype=float).tolist()},
        "sensor": {"noise_rad": 0.003},
    }
    if fit_table:
        doc["fit"] = fit_table
    return doc


def write_preset(path: str | Path, doc: dict, header: str = "") -> Path:
    """Write a preset document (with ``header`` as leading comment lines) and check it loads."""
    from sessions.resources import load_preset

    path = Path(path)
    if path.suffix != ".toml":
        raise ConfigError(f"--out {path} must end in .toml (a model preset)")
    if not path.parent.exists():
        raise ConfigError(f"folder {path.parent} does not exist; create it or choose another --out")
    comment = "".join(f"# {line}\n" for line in header.splitlines())
    path.write_text(comment + tomli_w.dumps(doc), "utf-8")
    load_preset(str(path))
    return path


def fit_table(objectives_mean, objectives_std, verify_seeds, data_files, digest, settings_text,
              seed: int, members: list | None = None) -> dict:
    """The [fit] table: what the fit saw and how good the chosen parameters are."""
    table = {
        "objectives": {k: float(v) for k, v in zip(OBJECTIVES, objectives_mean)},
        "objectives_std": {k: float(v) for k, v in zip(OBJECTIVES, objectives_std)},
        "verify_seeds": [int(s) for s in verify_seeds],
        "data": [str(Path(f).name) for f in data_files],
        "data_digest": digest,
        "settings": settings_text,
        "seed": int(seed),
        "software_version": _software_version(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if members:
        table["members"] = members
    return table

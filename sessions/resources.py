"""Reading the packaged data files: model presets and the posture library."""
from __future__ import annotations

import tomllib
from importlib import resources as importlib_resources
from pathlib import Path

import numpy as np

from core.errors import ConfigError
from core.presets import ModelPreset, parse_preset


def _files():
    return importlib_resources.files("resources")


def preset_names() -> list[str]:
    """Names of the packaged model presets."""
    return sorted(p.name[:-5] for p in _files().joinpath("models").iterdir() if p.name.endswith(".toml"))


def load_preset(name_or_path: str) -> ModelPreset:
    """A packaged preset by name (e.g. "default", "kamboj2024-s03") or a preset TOML path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" and path.exists():
        text, source = path.read_text("utf-8"), str(path)
    else:
        res = _files().joinpath("models", f"{name_or_path}.toml")
        if not res.is_file():
            raise ConfigError(f"unknown model preset '{name_or_path}'; known presets: "
                              f"{', '.join(preset_names())} (or give a path to a preset .toml)")
        text, source = res.read_text("utf-8"), f"preset {name_or_path}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source} is not valid TOML: {exc}") from None
    return parse_preset(data, source)


def load_postures(name: str = "asl") -> dict[str, np.ndarray]:
    """The posture library ``resources/postures/<name>.toml``: posture name -> joint angles (rad)."""
    data = tomllib.loads(_files().joinpath("postures", f"{name}.toml").read_text("utf-8"))
    n = int(data["meta"]["joints"])
    out = {}
    for key, values in data["postures"].items():
        arr = np.asarray(values, dtype=float)
        if arr.shape != (n,):
            raise ConfigError(f"posture library {name}: '{key}' has {arr.size} angles, expected {n}")
        out[key] = arr
    return out

"""Reading the packaged data files: model presets and the posture library."""
from __future__ import annotations

import tomllib
from importlib import resources as importlib_resources
from pathlib import Path

import numpy as np

from core.errors import ConfigError
from core.presets import ModelPreset, parse_preset
from sessions.config import read_text_file


def _files():
    return importlib_resources.files("resources")


def preset_names() -> list[str]:
    """Names of the packaged model presets."""
    return sorted(p.name[:-5] for p in _files().joinpath("models").iterdir() if p.name.endswith(".toml"))


def preset_text(name_or_path: str) -> tuple[str, str]:
    """(TOML text, source description) of a packaged preset or a preset TOML path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" and path.exists():
        return read_text_file(path, "model preset"), str(path)
    res = _files().joinpath("models", f"{name_or_path}.toml")
    if not res.is_file():
        raise ConfigError(f"unknown model preset '{name_or_path}'; known presets: "
                          f"{', '.join(preset_names())} (or give a path to a preset .toml)")
    return res.read_text("utf-8"), f"preset {name_or_path}"


def load_preset(name_or_path: str, text: str | None = None) -> ModelPreset:
    """A packaged preset by name (e.g. "default", "kamboj2024-s03") or a preset TOML path;
    ``text``: the preset's TOML as a session file stored it, used instead of looking it up."""
    if text is None:
        text, source = preset_text(name_or_path)
    else:
        source = f"preset {name_or_path} (as stored in the session file)"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source} is not valid TOML: {exc}") from None
    try:
        return parse_preset(data, source)
    except ConfigError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:
        raise ConfigError(f"{source} is not a valid model preset ({exc}); "
                          "resources/models/README.md describes the format") from None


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

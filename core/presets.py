"""Model presets: HML parameters, the learner's initial estimate and where they come from.

A preset is parsed from a plain mapping (the caller reads the TOML file), so this module stays
free of I/O. The participant's mapping (C, Phi, W) is not part of a preset: it comes from the
session's calibration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError
from core.model import HMLParams

PARAM_KEYS = ("gamma", "eta", "mu", "k_P", "sigma_u", "sigma_q", "a", "dt")


@dataclass(frozen=True)
class ModelPreset:
    """A named virtual participant. ``w_hat0`` (2 x 4) is W_hat at the start of a session;
    ``sensor_noise_rad`` the SD of the simulated glove's angle noise (rad)."""

    name: str
    params: HMLParams
    w_hat0: np.ndarray
    provenance: str
    description: str = ""
    sensor_noise_rad: float = 0.003


def parse_preset(data: dict, source: str = "preset") -> ModelPreset:
    """Build a :class:`ModelPreset` from the mapping of a preset TOML file.

    Raises :class:`ConfigError` naming the offending key (prefixed by ``source``).
    """
    def need(table, key, where):
        if key not in table:
            raise ConfigError(f"{source}: missing key '{where}{key}'")
        return table[key]

    meta = need(data, "preset", "")
    params_t = need(data, "params", "")
    values = {}
    for key in PARAM_KEYS:
        if key in ("a", "dt") and key not in params_t:
            continue
        v = need(params_t, key, "params.")
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ConfigError(f"{source}: 'params.{key}' must be a number, got {v!r}")
        values[key] = float(v)
    unknown = set(params_t) - set(PARAM_KEYS)
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {', '.join(sorted('params.' + k for k in unknown))}")
    try:
        params = HMLParams(**values)
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    init = need(data, "initial", "")
    w_hat0 = np.asarray(need(init, "w_hat", "initial."), dtype=float)
    if w_hat0.shape != (2, 4) or not np.all(np.isfinite(w_hat0)):
        raise ConfigError(f"{source}: 'initial.w_hat' must be a finite 2 x 4 array")
    noise = float(data.get("sensor", {}).get("noise_rad", 0.003))
    if not np.isfinite(noise) or noise < 0:
        raise ConfigError(f"{source}: 'sensor.noise_rad' must be >= 0")
    return ModelPreset(
        name=str(need(meta, "name", "preset.")),
        params=params,
        w_hat0=w_hat0,
        provenance=str(need(meta, "provenance", "preset.")),
        description=str(meta.get("description", "")),
        sensor_noise_rad=noise,
    )

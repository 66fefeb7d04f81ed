"""Model presets: HML parameters, the learner's initial estimate and where they come from.

A preset is parsed from a plain mapping (the caller reads the TOML file), so this module stays
free of I/O. The participant's mapping (C, Phi, W) is not part of a preset: it comes from the
session's calibration, and so does a *misaligned* initial estimate, W_hat(0) = s R(theta) W
(``[initial] rotation_deg``, ``scale``), which is computed from the session's calibrated W.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.settings import Setting, SettingError, setting_error, validate_table
from core.model import HMLParams, misaligned_w_hat

PARAM_KEYS = ("gamma", "eta", "mu", "k_P", "sigma_u", "sigma_q", "a", "dt")
#: Limits of a misaligned start: the rotation of the cursor plane (degrees) and the scale.
ROTATION_RANGE_DEG = (-180.0, 180.0)
SCALE_RANGE = (0.0, 10.0)


@dataclass(frozen=True)
class InitialEstimate:
    """The learner's W_hat at the start of a session: an explicit 2 x 4 matrix ``w_hat`` (rows
    as tuples, so that two estimates compare equal by value), or (``w_hat`` None) the
    misaligned model ``scale * R(rotation_deg) @ W`` of the session's W."""

    w_hat: tuple | None = None
    rotation_deg: float = 0.0
    scale: float = 1.0

    @classmethod
    def explicit(cls, w_hat) -> "InitialEstimate":
        return cls(w_hat=tuple(map(tuple, np.asarray(w_hat, dtype=float).tolist())))

    def as_table(self) -> dict:
        """The ``[initial]`` table of a preset file that parses back to this estimate."""
        if self.w_hat is not None:
            return {"w_hat": [list(row) for row in self.w_hat]}
        return {"rotation_deg": self.rotation_deg, "scale": self.scale}

    def for_mapping(self, W) -> np.ndarray:
        """W_hat(0) (2 x 4) for a participant whose calibrated synergy weights are ``W``."""
        if self.w_hat is not None:
            return np.array(self.w_hat, dtype=float)
        return misaligned_w_hat(W, self.rotation_deg, self.scale)


@dataclass(frozen=True)
class ModelPreset:
    """A named virtual participant. ``initial`` gives W_hat at the start of a session
    (:meth:`w_hat0` for a mapping); ``sensor_noise_rad`` the SD of the simulated glove's angle
    noise (rad)."""

    name: str
    params: HMLParams
    initial: InitialEstimate
    provenance: str
    description: str = ""
    sensor_noise_rad: float = 0.003

    def w_hat0(self, W) -> np.ndarray:
        """W_hat(0) (2 x 4) of this learner on a mapping with synergy weights ``W`` (2 x 4)."""
        return self.initial.for_mapping(W)


def _w_hat_rule(value) -> str | None:
    try:
        w_hat = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        w_hat = None
    if w_hat is None or w_hat.shape != (2, 4) or not np.all(np.isfinite(w_hat)):
        return f"must be a finite 2 x 4 array of numbers, got {value!r}"
    return None


#: The ``[initial]`` table: an explicit W_hat(0), or a misaligned start (rotation, scale).
INITIAL = {"w_hat": Setting("any", None, rule=_w_hat_rule),
           "rotation_deg": Setting("number", None, *ROTATION_RANGE_DEG, help="degrees"),
           "scale": Setting("number", 1.0, *SCALE_RANGE)}
#: The ``[params]`` table: the HML parameters (``a`` and ``dt`` have defaults in HMLParams).
PARAMS = {**{key: Setting("number", lo=0.0) for key in PARAM_KEYS if key not in ("a", "dt")},
          "a": Setting("number", None, lo=0.0), "dt": Setting("number", None, lo=0.0, open_lo=True, help="s")}
#: The ``[preset]`` and ``[sensor]`` tables.
META = {"name": Setting("str", nonempty=True), "provenance": Setting("str"), "description": Setting("str", "")}
SENSOR = {"noise_rad": Setting("number", 0.003, lo=0.0, help="rad")}


def parse_initial(init: dict, source: str) -> InitialEstimate:
    """The ``[initial]`` table: ``w_hat = [[..4..], [..4..]]``, or ``rotation_deg`` (-180..180)
    with an optional ``scale`` (0..10, default 1). SettingError names the key."""
    values = validate_table(init, INITIAL, "initial.", source, defaults=False)
    if "w_hat" in values:
        if {"rotation_deg", "scale"} & set(values):
            raise setting_error("initial", "must give either 'initial.w_hat' or 'initial.rotation_deg' "
                                "(with 'initial.scale'), not both", source)
        return InitialEstimate.explicit(values["w_hat"])
    if "rotation_deg" not in values:
        raise SettingError(f"{source}: missing key 'initial.w_hat' (or 'initial.rotation_deg')",
                           "initial.w_hat")
    return InitialEstimate(rotation_deg=values["rotation_deg"], scale=values.get("scale", 1.0))


def parse_preset(data: dict, source: str = "preset") -> ModelPreset:
    """Build a :class:`ModelPreset` from the mapping of a preset TOML file.

    Raises :class:`core.settings.SettingError` naming the offending key (prefixed by
    ``source``), checked against :data:`META`, :data:`PARAMS`, :data:`INITIAL`, :data:`SENSOR`.
    """
    for table in ("preset", "params", "initial"):
        if table not in data:
            raise SettingError(f"{source}: missing key '{table}'", table)
    meta = validate_table(data["preset"], META, "preset.", source)
    values = validate_table(data["params"], PARAMS, "params.", source, defaults=False)
    params = HMLParams(**values)
    initial = parse_initial(data["initial"], source)
    sensor = validate_table(data.get("sensor", {}), SENSOR, "sensor.", source)
    return ModelPreset(name=meta["name"], params=params, initial=initial,
                       provenance=meta["provenance"], description=meta["description"],
                       sensor_noise_rad=sensor["noise_rad"])

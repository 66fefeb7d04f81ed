"""Configuration: defaults, overrides, and errors that name the key."""
import tomllib

import pytest

from core.errors import ConfigError
from sessions import config as cfg


def test_defaults_resolve_and_round_trip_through_toml():
    c = cfg.resolve()
    assert c["protocol.blocks"] == 8 and c["protocol.trials_per_block"] == 60
    assert c["session.curriculum"] == "random"
    again = cfg.resolve(tomllib.loads(c.to_toml()))
    assert again.data == c.data


def test_overrides_nested_and_dotted():
    c = cfg.resolve({"protocol": {"blocks": 2}, "session.seed": 9})
    assert c["protocol.blocks"] == 2 and c["session.seed"] == 9
    assert c["protocol.trials_per_block"] == 60


@pytest.mark.parametrize("override, key", [
    ({"protocol.blocks": 0}, "protocol.blocks"),
    ({"protocol.blocks": "eight"}, "protocol.blocks"),
    ({"protocol.max_trial_s": -1.0}, "protocol.max_trial_s"),
    ({"glove.source": "webcam"}, "glove.source"),
    ({"glove.realtime": "yes"}, "glove.realtime"),
    ({"calibration.postures": ["A", "B"]}, "calibration.postures"),
    ({"session.seed": True}, "session.seed"),
])
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ConfigError, match=f"'{key}'"):
        cfg.resolve(override)


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match="unknown key 'protocol.blokcs'"):
        cfg.resolve({"protocol": {"blokcs": 3}})


def test_files_missing_broken_and_bad(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        cfg.load(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[protocol\nblocks = 2\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        cfg.load(broken)
    bad = tmp_path / "bad.toml"
    bad.write_text("[protocol]\ntrials_per_block = -4\n")
    with pytest.raises(ConfigError, match=rf"{bad.name}.*'protocol.trials_per_block'"):
        cfg.load(bad)
    good = tmp_path / "good.toml"
    good.write_text('[session]\nparticipant = "P042"\n[curriculum.settings]\nanything = 1\n')
    c = cfg.load(good)
    assert c["session.participant"] == "P042" and c["curriculum.settings"] == {"anything": 1}


# -- bounds of every numeric setting (table-driven) --------------------------------------------
def _documented_ranges():
    """key -> the range written beside it in resources/default_config.toml."""
    import re
    from importlib import resources as importlib_resources

    text = importlib_resources.files("resources").joinpath("default_config.toml").read_text("utf-8")
    found, section = {}, None
    for line in text.splitlines():
        if m := re.match(r"^\[([^\]]+)\]", line):
            section = m.group(1)
        elif m := re.match(r"^(\w+)\s*=.*#\s*range ([\[(][^\]]+\])", line):
            found[f"{section}.{m.group(1)}"] = m.group(2)
    return found


def test_every_numeric_setting_has_a_documented_finite_range():
    defaults = cfg.resolve()
    numeric = {k for k, v in cfg.flatten(defaults.data) if isinstance(v, (int, float))
               and not isinstance(v, bool)}
    numeric |= {f"estimator.{k}" for k, v in defaults["estimator"].items()
                if isinstance(v, (int, float)) and not isinstance(v, bool)}
    assert numeric == set(cfg.BOUNDS)  # no numeric setting without a range, no stale range
    documented = _documented_ranges()
    for key in cfg.BOUNDS:
        assert documented.get(key) == cfg.range_text(key), key


def _cases():
    for key, (kind, lo, hi, open_lo) in cfg.BOUNDS.items():
        step = 1 if kind is int else max(1e-9, 1e-6 * hi)
        if not open_lo:
            yield key, lo, True
        yield key, lo - step if not open_lo else lo, False
        yield key, hi, True
        yield key, hi + step, False
        yield key, float("inf"), False
        yield key, float("nan"), False
        yield key, "3", False
        yield key, True, False
        if kind is int:
            yield key, lo + 0.5, False


@pytest.mark.parametrize("key, value, ok", list(_cases()))
def test_each_bound_is_checked_before_anything_is_written(key, value, ok):
    if ok:
        assert cfg.resolve({key: value})[key] == value
    else:
        with pytest.raises(ConfigError, match=rf"^config: '{key}' must be .* in [\[(]"):
            cfg.resolve({key: value})


@pytest.mark.parametrize("name, ok", [("P007", True), ("s-12_b", True), ("John Smith", False),
                                      ("John", False), ("P 7", False), ("P7!", False), ("", False)])
def test_the_pseudonym_rule_of_the_gui_holds_in_config_files(tmp_path, name, ok):
    path = tmp_path / "c.toml"
    path.write_text(f'[session]\nparticipant = "{name}"\n')
    if ok:
        assert cfg.load(path)["session.participant"] == name
    else:
        with pytest.raises(ConfigError, match="'session.participant'"):
            cfg.load(path)


@pytest.mark.parametrize("raw, why", [
    ('[session]\nseed = 2\n'.encode("utf-16"), "UTF-16"),
    (b"\xef\xbb\xbf[session]\nseed = 2\n", "byte-order mark"),
    (b"[session]\nparticipant = \"P\xe97\"\n", "not UTF-8"),
    (b"\x00\x01\x02binary", "binary"),
])
def test_config_files_in_other_encodings_get_one_line(tmp_path, raw, why):
    path = tmp_path / "c.toml"
    path.write_bytes(raw)
    with pytest.raises(ConfigError, match=why):
        cfg.load(path)
    with pytest.raises(ConfigError, match="is a folder"):
        cfg.load(tmp_path)


W_HAT = "w_hat = [[0.0, 0.0, 1e-4, 0.0], [0.0, 0.0, 0.0, 1e-4]]"


@pytest.mark.parametrize("preset, old, new", [
    ("near-zero", "[params]", "[params"),  # not TOML
    ("near-zero", "gamma = 0.17", 'gamma = "fast"'),
    ("near-zero", W_HAT, "w_hat = [[1, 2, 3, 4], [4, 5]]"),  # ragged
    ("near-zero", W_HAT, 'w_hat = [["a", 2, 3, 4], [4, 5, 6, 7]]'),  # not numeric
    ("near-zero", W_HAT, "w_hat = 7"),
    ("near-zero", W_HAT, "w_hat = [[[1]]]"),
    ("near-zero", "noise_rad = 0.003", "noise_rad = [1, 2]"),
    ("near-zero", "[params]", "params = 3\n[x]"),
    ("default", "rotation_deg = 90.0", 'rotation_deg = "ninety"'),
    ("default", "rotation_deg = 90.0", "rotation_deg = 400.0"),
    ("default", "scale = 1.0", "scale = [1, 2]"),
])
def test_malformed_presets_are_one_line(tmp_path, preset, old, new):
    from importlib import resources as importlib_resources

    from sessions.resources import load_preset

    good = importlib_resources.files("resources").joinpath(f"models/{preset}.toml").read_text("utf-8")
    assert old in good
    path = tmp_path / "bad.toml"
    path.write_text(good.replace(old, new))
    with pytest.raises(ConfigError, match="bad.toml") as info:
        load_preset(str(path))
    assert "\n" not in str(info.value)


def test_a_preset_path_that_is_a_folder_or_binary_is_one_line(tmp_path):
    from sessions.resources import load_preset

    folder = tmp_path / "dir.toml"
    folder.mkdir()
    with pytest.raises(ConfigError, match="is a folder"):
        load_preset(str(folder))
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\x00\xff\x10" * 10)
    with pytest.raises(ConfigError, match="bin.toml is not UTF-8"):
        load_preset(str(binary))


def test_the_command_line_refuses_out_of_range_values_without_a_file(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "c.toml"
    bad.write_text("[estimator]\nparticles = 1000000000000\n")
    out = tmp_path / "s.h5"
    proc = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--config", str(bad),
                           "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"curriculum-console: error: {bad}: 'estimator.particles' must be an integer in [2, 100000], "
        "got 1000000000000"]
    assert not out.exists()
    proc = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--seed", str(2**70),
                           "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "'session.seed' must be an integer in [0, 4294967295]" in proc.stderr
    assert not out.exists()

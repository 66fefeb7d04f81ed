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

"""The example plugin of docs/plugins.md, loaded from the page, registered and run."""
import re
import sys
import types
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

from core.curriculum import PlanContext, TrialSummary
from core.errors import ConfigError
from plugins import registry
from sessions.config import resolve
from sessions.session_file import read_session
from sessions.simulate import build_simulated

DOC = Path(__file__).resolve().parents[2] / "docs" / "plugins.md"


@pytest.fixture
def example(monkeypatch):
    """The page's first Python block as module ``lab_example``, registered as 'least-practised'."""
    code = re.search(r"```python\n(.*?)```", DOC.read_text("utf-8"), re.S).group(1)
    module = types.ModuleType("lab_example")
    exec(compile(code, str(DOC), "exec"), module.__dict__)  # our own documentation page
    monkeypatch.setitem(sys.modules, "lab_example", module)
    eps = dict(registry.available())
    eps["least-practised"] = EntryPoint("least-practised", "lab_example:LeastPractised", registry.GROUP)
    monkeypatch.setattr(registry, "available", lambda: eps)
    return module


def test_the_example_registers_and_runs_a_session_choosing_the_least_practised_pair(example, tmp_path):
    config = resolve({"session.curriculum": "least-practised", "protocol.blocks": 1,
                      "protocol.trials_per_block": 14, "protocol.familiarization_s": 0.5,
                      "calibration.hold_s": 0.8, "calibration.settle_s": 0.5,
                      "curriculum": {"settings": {"count_uncaptured": True}}})
    session = build_simulated(config, tmp_path / "s.h5")
    assert type(session.runner.curriculum).__name__ == "LeastPractised"
    assert session.runner.run() == "completed"
    d = read_session(tmp_path / "s.h5")
    dec = d.tables["decisions"]
    assert not dec["fallback"].any()
    starts = [2] + list(dec["chosen"][:-1])
    counts = {}
    for s, c, q in zip(starts, dec["chosen"], dec["q_values"]):
        cands = [t for t in range(4) if t != s]
        expected = [counts.get((s, t), 0) for t in cands]
        np.testing.assert_array_equal(q[:3], expected)  # its Q values are the pair counts
        assert counts.get((s, c), 0) == min(expected)  # and it chose a least-practised pair
        counts[(s, c)] = counts.get((s, c), 0) + 1


def test_the_example_validates_its_settings(example):
    with pytest.raises(ConfigError, match="curriculum.settings.count_uncaptured"):
        example.LeastPractised({"count_uncaptured": "no"})
    with pytest.raises(ConfigError, match="unknown key"):
        example.LeastPractised({"horizon": 2})
    plugin = example.LeastPractised({"count_uncaptured": False})
    missed = TrialSummary(0, 0, 2, 0, 30.0, False, 2.0, 0.5)
    d = plugin.choose(PlanContext(1, 2, (missed,), seed=1))
    assert d.q_values == (0.0, 0.0, 0.0)  # the timed-out trial does not count

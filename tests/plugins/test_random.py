"""The random curriculum and plugin discovery."""
import numpy as np
import pytest
from scipy.stats import chisquare

from core.curriculum import PlanContext
from core.errors import ConfigError, PluginError
from plugins import registry
from plugins.random_curriculum import RandomCurriculum


def ctx(current, seed):
    return PlanContext(trial_index=0, current=current, history=(), seed=seed)


def test_uniform_over_the_three_other_targets_and_repeatable():
    plugin = RandomCurriculum()
    for current in range(4):
        picks = [plugin.choose(ctx(current, s)).chosen for s in range(3000)]
        assert current not in picks
        counts = np.bincount(picks, minlength=4)[[k for k in range(4) if k != current]]
        assert chisquare(counts).pvalue > 0.001
        d = plugin.choose(ctx(current, 5))
        assert d.probabilities == pytest.approx((1 / 3,) * 3) and not d.fallback
        assert plugin.choose(ctx(current, 5)) == d


def test_discovery_by_name_and_a_clear_error_for_unknown_names():
    assert registry.load("random") is RandomCurriculum
    with pytest.raises(PluginError, match=r"unknown curriculum 'randum'; known curricula: .*random"):
        registry.load("randum")


def test_random_takes_no_settings():
    with pytest.raises(ConfigError, match="curriculum.settings"):
        RandomCurriculum({"tau": 0.2})

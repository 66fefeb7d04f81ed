"""The performance heuristic on hand-built histories."""
import numpy as np
import pytest

from core.curriculum import PlanContext, TrialSummary
from core.errors import ConfigError
from plugins.heuristic import HeuristicCurriculum


def trial(i, start, target, re, sot):
    return TrialSummary(index=i, block=0, start=start, target=target, duration=2.0, captured=True,
                        re=re, sot=sot)


# from target 2 the candidates are 0, 1, 3
HISTORY = (
    trial(0, 2, 0, 0.90, 0.10),   # pair (2,0)
    trial(1, 0, 2, 5.00, 0.90),   # pair (0,2): not from the current target, ignored
    trial(2, 2, 1, 0.40, 0.05),   # pair (2,1)
    trial(3, 1, 2, 0.10, 0.01),
    trial(4, 2, 3, 0.20, 0.02),   # pair (2,3)
    trial(5, 3, 2, 0.30, 0.03),
    trial(6, 2, 0, 0.30, 0.02),   # pair (2,0) again
    trial(7, 0, 2, 0.30, 0.02),
    trial(8, 2, 1, 1.40, 0.15),   # pair (2,1) again
    trial(9, 1, 2, 0.30, 0.02),
)


def context(history, current=2, seed=0):
    return PlanContext(trial_index=len(history), current=current, history=tuple(history), seed=seed)


def test_the_costliest_pair_from_the_current_target_is_chosen():
    d = HeuristicCurriculum().choose(context(HISTORY))
    # all trials: (2,0): RE 0.6, SoT 0.06 -> 1.2; (2,1): RE 0.9, SoT 0.10 -> 1.9; (2,3): 0.2 + 0.2 = 0.4
    np.testing.assert_allclose(d.q_values, [1.2, 1.9, 0.4], rtol=1e-12)
    assert d.candidates == (0, 1, 3) and d.chosen == 1
    assert d.probabilities == (0.0, 1.0, 0.0) and not d.fallback


def test_the_window_keeps_only_the_latest_trials_of_each_pair():
    d = HeuristicCurriculum({"window": 1}).choose(context(HISTORY[:8]))
    # last of (2,0): 0.3 + 0.2 = 0.5; (2,1): 0.4 + 0.5 = 0.9; (2,3): 0.4
    np.testing.assert_allclose(d.q_values, [0.5, 0.9, 0.4], rtol=1e-12)
    assert d.chosen == 1


def test_weights_change_the_ranking():
    # first 8 trials, SoT alone: (2,0) 0.06, (2,1) 0.05, (2,3) 0.02 -> 0 (with RE it would be 1)
    d = HeuristicCurriculum({"re_weight": 0.0, "sot_weight": 1.0}).choose(context(HISTORY[:8]))
    np.testing.assert_allclose(d.q_values, [0.06, 0.05, 0.02], rtol=1e-12)
    assert d.chosen == 0


def test_a_pair_not_yet_played_goes_first_and_ties_are_drawn_with_the_seed():
    d = HeuristicCurriculum().choose(context(HISTORY[:2]))  # only (2,0) played from 2
    assert np.isnan(d.q_values[1]) and np.isnan(d.q_values[2])
    assert d.probabilities == (0.0, 0.5, 0.5) and d.chosen in (1, 3)
    chosen = {HeuristicCurriculum().choose(context(HISTORY[:2], seed=s)).chosen for s in range(20)}
    assert chosen == {1, 3}
    first = HeuristicCurriculum().choose(context((), seed=3))
    assert first.probabilities == pytest.approx((1 / 3,) * 3)
    assert first.chosen == HeuristicCurriculum().choose(context((), seed=3)).chosen  # repeatable


@pytest.mark.parametrize("settings, key", [({"window": -1}, "window"), ({"window": 2.5}, "window"),
                                           ({"sot_weight": "ten"}, "sot_weight"),
                                           ({"plan_ahead": 1}, "plan_ahead"),
                                           ({"re_weight": float("nan")}, "re_weight")])
def test_bad_settings_name_the_key(settings, key):
    with pytest.raises(ConfigError, match=f"curriculum.settings.{key}"):
        HeuristicCurriculum(settings)


def test_unknown_settings_are_listed_with_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown key 'curriculum\.settings\.horizon' \(known: "
                                          r"curriculum\.settings\.window, curriculum\.settings\.re_weight"):
        HeuristicCurriculum({"horizon": 4})

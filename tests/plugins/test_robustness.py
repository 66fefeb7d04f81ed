"""Plugins that fail, hang, cheat or dawdle never stop a session: the fallback decides, the
file records what happened, and no trial is lost. Also the runner's planning modes."""
import threading
import time
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from console.cli import main
from core.curriculum import Belief, Curriculum, Decision, admissible, random_decision
from core.errors import PluginError
from core.estimator import Estimator
from core.game import TARGETS
from plugins import registry
from sessions.config import resolve
from sessions.events import DecisionMade
from sessions.session_file import read_session
from sessions.simulate import build_simulated

SMALL = {"protocol.blocks": 2, "protocol.trials_per_block": 3, "protocol.familiarization_s": 0.5,
         "calibration.hold_s": 0.8, "calibration.settle_s": 0.5, "protocol.decision_deadline_s": 0.2}


def run_with(tmp_path, plugin, estimator=None, subscribers=(), **extra):
    session = build_simulated(resolve({**SMALL, **extra}), tmp_path / "s.h5", estimator=estimator,
                              subscribers=subscribers)
    session.runner.curriculum = plugin
    status = session.runner.run()
    return status, read_session(tmp_path / "s.h5")


def check_complete(status, d):
    """Every trial ran, has its decision row, and played the target its decision chose."""
    assert status == "completed" and d.attrs["status"] == "completed"
    assert d.rows("trials") == 6 and d.rows("decisions") == 6
    dec = d.tables["decisions"]
    np.testing.assert_array_equal(dec["trial"], np.arange(6))
    np.testing.assert_array_equal(TARGETS[dec["chosen"]], d.tables["trials"]["target"])
    starts = [2] + list(dec["chosen"][:-1])
    assert all(c in admissible(s) for s, c in zip(starts, dec["chosen"]))
    return dec


def events(d):
    return list(zip(d.tables["events"]["kind"], d.tables["events"]["message"]))


class Scripted(Curriculum):
    """Random choices, except ``bad(k, context)`` for the trials in ``bad_trials``."""

    name = "scripted"

    def __init__(self, bad_trials, bad):
        super().__init__()
        self.bad_trials, self.bad = set(bad_trials), bad

    def choose(self, context):
        if context.trial_index in self.bad_trials:
            return self.bad(context)
        return random_decision(context.current, context.seed)


def raise_(context):
    raise RuntimeError("model exploded")


def test_a_plugin_that_raises_is_replaced_by_the_fallback_for_that_trial(tmp_path):
    status, d = run_with(tmp_path, Scripted({2, 4}, raise_))
    dec = check_complete(status, d)
    np.testing.assert_array_equal(dec["fallback"], [0, 0, 1, 0, 1, 0])
    errors = [m for k, m in events(d) if k == "error"]
    assert len(errors) == 2
    assert "'scripted' failed for trial 3 (RuntimeError: model exploded)" in errors[0]
    assert "random fallback" in errors[0] and "trial 5" in errors[1]
    assert np.isnan(dec["planning_ms"][[2, 4]]).all() and np.isfinite(dec["planning_ms"][[0, 1, 3, 5]]).all()


def test_garbage_and_inadmissible_targets_are_refused(tmp_path):
    def garbage(context):
        if context.trial_index == 1:
            return "target 3, trust me"
        # the current target again: a Decision, but not an admissible one
        c = context.current
        return Decision(c, (c,) + admissible(c)[:2], (1.0, 0.0, 0.0))

    status, d = run_with(tmp_path, Scripted({1, 3}, garbage))
    dec = check_complete(status, d)
    np.testing.assert_array_equal(dec["fallback"], [0, 1, 0, 1, 0, 0])
    msgs = [m for k, m in events(d) if k == "error"]
    assert "PluginError" in msgs[0] and "'target 3, trust me'" in msgs[0]
    assert "not a Decision among" in msgs[1]


def test_a_slow_plugin_misses_the_deadline_and_its_late_answer_is_dropped(tmp_path):
    def slow(context):
        time.sleep(1.6)
        return random_decision(context.current, context.seed)

    # on the virtual clock the wait is the 0.2 s deadline plus the glove time of the trial the
    # plan ran beside (as in real time), here at most max_trial_s = 1 s: 1.2 s < 1.6 s
    status, d = run_with(tmp_path, Scripted({2}, slow), **{"protocol.max_trial_s": 1.0})
    dec = check_complete(status, d)
    assert dec["fallback"][2] == 1
    beside_ms = 1e3 * d.tables["trials"]["duration"][1]  # trial 3 was planned beside trial 2
    assert beside_ms + 180 < dec["waited_ms"][2] < beside_ms + 500  # not the 1.6 s
    warnings = [m for k, m in events(d) if k == "warning"]
    assert any(f"missed the 0.2 s deadline (plus the {beside_ms / 1e3:.2f} s of the trial it was planned "
               "beside) for trial 3" in m for m in warnings)
    # the trials after it waited at most for the late call during the glove time of the trial
    # beside which they were planned, and for their own plan within the deadline: never the 1.6 s
    beside_later_ms = 1e3 * d.tables["trials"]["duration"][2:-1]
    assert (dec["waited_ms"][3:] < beside_later_ms + 200 + 300).all()


def test_a_hung_plugin_does_not_make_every_later_trial_wait_the_deadline(tmp_path):
    release = threading.Event()

    def hang(context):
        release.wait(30)
        return random_decision(context.current, context.seed)

    runner = []

    def release_after_trial_5(event):
        """Release the hung call at trial 5's decision and wait (in the runner's thread) until
        it has returned, so that trial 6 is planned normally however busy the machine is."""
        if event.trial == 4:
            release.set()
            end = time.monotonic() + 10
            while runner[0].plan_running_late and time.monotonic() < end:
                time.sleep(0.005)

    # trials of at most 1 s of glove time, which trials 4 and 5 wait for the hung call
    config = resolve({**SMALL, "protocol.decision_deadline_s": 0.3, "protocol.max_trial_s": 1.0})
    session = build_simulated(config, tmp_path / "s.h5", subscribers=((DecisionMade, release_after_trial_5),))
    session.runner.curriculum = Scripted({2}, hang)
    runner.append(session.runner)
    try:
        status = session.runner.run()
    finally:
        release.set()
    d = read_session(tmp_path / "s.h5")
    dec = check_complete(status, d)
    assert dec["fallback"][2] == 1 and dec["waited_ms"][2] > 280
    # trials 4 and 5 were given up (the hung call blocks the planner) after waiting for it the
    # glove time of the trial beside which they were planned (what that trial gives it in real
    # time, where they would get the fallback at once), not that plus the 0.3 s deadline
    assert dec["fallback"][3] == 1 and dec["fallback"][4] == 1
    beside_ms = 1e3 * d.tables["trials"]["duration"][2:4]
    assert (dec["waited_ms"][3:5] >= beside_ms - 1).all()
    assert (dec["waited_ms"][3:5] < beside_ms + 250).all()  # well below it plus the deadline
    busy = [m for k, m in events(d) if "still busy" in m]
    assert len(busy) == 2 and "trial 4" in busy[0]
    assert dec["fallback"][5] == 0  # released: planning is back


class FailingWithHeuristicFallback(Curriculum):
    name = "failing"
    fallback = "heuristic"

    def choose(self, context):
        raise PluginError("always broken")


def test_the_configured_heuristic_fallback_decides_with_the_history(tmp_path):
    seen = []
    status, d = run_with(tmp_path, FailingWithHeuristicFallback(),
                         subscribers=((DecisionMade, lambda e: seen.append(e.decision)),))
    dec = check_complete(status, d)
    assert dec["fallback"].all()
    # the heuristic's rule on the pair costs (its Q values): a pair not played yet first, else
    # the costliest; and the costs come from the session's history
    assert any(np.isfinite(s.q_values).any() for s in seen)
    for s in seen:
        q = np.array(s.q_values)
        i = s.candidates.index(s.chosen)
        assert np.isnan(q[i]) if np.isnan(q).any() else q[i] == q.max()
    assert all("heuristic fallback" in m for k, m in events(d) if k == "error")


class Recorder(Curriculum):
    """Remembers what each call saw; plans ahead unless told otherwise."""

    name = "recorder"
    uses_belief = True

    def __init__(self, plan_ahead=True):
        super().__init__()
        self.plan_ahead = plan_ahead
        self.seen = []

    def choose(self, context):
        last = context.history[-1].index if context.history else -1
        b = None if context.belief is None else float(context.belief.w_hat[0, 0, 0])
        self.seen.append((context.trial_index, last, len(context.history), b))
        return random_decision(context.current, context.seed)


class CountingEstimator(Estimator):
    """Lags like a real filter (``delay_s`` a trial); its belief encodes how many trials it has
    filtered."""

    def __init__(self, delay_s=0.03):
        self.done = 0
        self.delay_s = delay_s

    def begin(self, mapping, seed):
        self.done = 0

    def update(self, trial):
        time.sleep(self.delay_s)
        self.done += 1
        return {"w_hat_mean": np.zeros((2, 4)), "w_hat_std": np.zeros((2, 4)), "fme_mean": 1.0,
                "fme_lo": 1.0, "fme_hi": 1.0, "ess": 1.0}

    def belief(self):
        return Belief(np.full((1, 2, 4), float(self.done)), np.ones(1))


def test_planning_ahead_sees_the_trials_before_the_running_one_and_their_belief(tmp_path):
    plugin = Recorder(plan_ahead=True)
    status, d = run_with(tmp_path, plugin, estimator=CountingEstimator())
    check_complete(status, d)
    for k, last, n, b in plugin.seen:
        assert last == k - 2 or (k == 0 and last == -1)  # trial k-1 is running
        assert b == n  # the belief covers exactly the finished trials, however far the filter lags


def test_on_the_virtual_clock_a_plan_waiting_for_a_slow_filter_gets_the_time_real_time_gives(tmp_path):
    """A planning-ahead curriculum that waits for the filter's belief: in real time it has the
    whole trial beside which it plans, so a filter of 0.3 s a trial keeps up. On the virtual
    clock the game plays that trial in milliseconds; with the bare 0.2 s deadline every plan
    was late and every trial the fallback's."""
    plugin = Recorder(plan_ahead=True)
    status, d = run_with(tmp_path, plugin, estimator=CountingEstimator(delay_s=0.3))
    dec = check_complete(status, d)
    assert not dec["fallback"].any()
    assert [b for _, _, _, b in plugin.seen] == [n for _, _, n, _ in plugin.seen]  # each saw its belief
    assert not [m for k, m in events(d) if k == "warning" and "deadline" in m]


def test_the_papers_mode_plans_after_the_trial_before_has_ended(tmp_path):
    plugin = Recorder(plan_ahead=False)
    status, d = run_with(tmp_path, plugin, estimator=CountingEstimator())
    check_complete(status, d)
    assert [(k, last) for k, last, _, _ in plugin.seen] == [(k, k - 1) for k in range(6)]
    assert all(b == n for _, _, n, b in plugin.seen)


def test_a_plugin_that_fails_to_import_is_a_clear_error_before_anything_is_written(tmp_path, monkeypatch, capsys):
    broken = EntryPoint(name="broken", value="no_such_module_for_tests:Plugin", group=registry.GROUP)
    monkeypatch.setattr(registry, "available", lambda: {"broken": broken})
    with pytest.raises(PluginError, match="curriculum 'broken' failed to load \\(ModuleNotFoundError"):
        registry.load("broken")
    out = tmp_path / "s.h5"
    assert main(["simulate", "--curriculum", "broken", "--trials", "6", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reinstall or remove the plugin package" in err[0]
    assert not out.exists()


def test_the_registered_plugins_are_looked_up_once_per_process_and_handed_out_as_copies(monkeypatch):
    """Every lookup of the installed distributions' entry points costs about 10 ms and a
    session's start asks several times; a caller's change to its dict reaches nobody else."""
    import plugins.registry as reg

    calls = []
    real = reg.entry_points

    def counting(group):
        calls.append(group)
        return real(group=group)

    monkeypatch.setattr(reg, "entry_points", counting)
    reg._registered.cache_clear()
    try:
        first = reg.discover(reg.GROUP)
        assert {"random", "heuristic", "snmpc"} <= set(first)
        first.pop("random")
        again = reg.discover(reg.GROUP)
        assert "random" in again and calls == [reg.GROUP]
    finally:
        reg._registered.cache_clear()

"""Screenshots of the console's main views for docs/gui.md, made offscreen from a real session.

    QT_QPA_PLATFORM=offscreen python -m console.gui.screenshots [--out docs/screenshots]

Runs a short simulated session (SNMPC, 2 blocks x 6 trials, virtual clock) through the real
windows, clicking what an experimenter clicks, and saves ``QWidget.grab()`` of each view. The
participant's game is shown at real moments of that session, read back from its file: early
in a trial, after 2 s (the red square) and, when the session has one, with the cursor beyond
the window (drawn at its edge).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CONFIG = """\
[session]
participant = "P007"
curriculum = "snmpc"

[protocol]
blocks = 2
trials_per_block = 6
familiarization_s = 1.0

[calibration]
hold_s = 0.6

[glove]
realtime = false

[curriculum.settings]
samples = 8
"""


def wait_until(app, condition, timeout: float = 120.0) -> None:
    """Process events until ``condition()`` holds (RuntimeError after ``timeout`` s)."""
    t0 = time.monotonic()
    while not condition():
        if time.monotonic() - t0 > timeout:
            raise RuntimeError("the session did not get there in time")
        app.processEvents()
        time.sleep(0.005)


def game_moment(data, k: int, t_in_trial: float):
    """A runner snapshot of trial ``k`` (0-based) at ``t_in_trial`` s, from a session file."""
    from sessions.runner import Snapshot

    trials, stream = data.tables["trials"], data.tables["stream"]
    mask = stream["trial"] == k
    t, x = stream["t"][mask], stream["x"][mask]
    i = min(int(np.searchsorted(t - t[0], t_in_trial)), len(t) - 1)
    return Snapshot(phase="training", status="running", paused=False, block=int(trials["block"][k]) + 1,
                    trial=k, trials_total=data.rows("trials"), target=tuple(trials["target"][k]),
                    start=tuple(trials["start"][k]), cursor=tuple(x[i]), posture=None,
                    elapsed_in_trial=float(t[i] - t[0]), message="")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/screenshots", help="folder of the PNGs")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from console.gui.app import make_app
    from console.gui.game_view import GameView, game_state
    from console.gui.main_window import MainWindow
    from sessions.session_file import read_session

    app = make_app()
    folder = Path(tempfile.mkdtemp(prefix="screenshots-"))
    (folder / "session.toml").write_text(CONFIG)
    window = MainWindow(warm_up=False)
    window.resize(1280, 820)
    window.show()
    form = window.setup
    form.config_path.setText(str(folder / "session.toml"))
    form.apply_config_file()
    form.output.setText(str(folder / "P007-demo.h5"))
    app.processEvents()
    shots = {"setup.png": window.grab()}

    form.request_start()
    wizard = window.wizard
    wizard.resize(900, 620)
    for page in wizard.posture_pages:
        page.record.click()
        wait_until(app, page.isComplete)
        if page.name == "L":
            wait_until(app, lambda: page.bars.live is not None)
            shots["wizard-posture.png"] = wizard.grab()
        wizard.next()
    app.processEvents()
    shots["wizard-mapping.png"] = wizard.grab()
    wizard.accept()

    panel = window.panel
    panel.start_button.click()
    wait_until(app, panel.resume_button.isEnabled)  # the break before block 2
    app.processEvents()
    shots["session-break.png"] = window.grab()
    panel.resume_button.click()
    wait_until(app, lambda: panel.final_status is not None)
    app.processEvents()
    shots["session-done.png"] = window.grab()

    path = folder / "P007-demo.h5"
    data = read_session(path)
    game = GameView()
    game.resize(600, 600)
    trials, stream = data.tables["trials"], data.tables["stream"]
    moments = {"game.png": (1, 0.6)}
    late = np.flatnonzero(trials["duration"][1:] > 2.5) + 1
    if len(late):
        moments["game-late.png"] = (int(late[0]), 2.2)
    outside = np.flatnonzero((stream["trial"] > 0) & ((stream["x"] < 0) | (stream["x"] > 5)).any(axis=1))
    if len(outside):  # the cursor beyond the window: drawn at its edge
        i = int(outside[0])
        k = int(stream["trial"][i])
        moments["game-edge.png"] = (k, float(stream["t"][i] - stream["t"][stream["trial"] == k][0]))
    for name, (k, t) in moments.items():
        score = f"Score {trials['score'][k - 1]}"
        game.show_state(game_state(game_moment(data, k, t), score, ""))
        shots[name] = game.grab()

    review = window.open_review(path)
    review.resize(1100, 760)
    review.trial_spin.setValue(3)
    app.processEvents()
    shots["review-trial.png"] = review.grab()
    review.tabs.setCurrentIndex(1)
    app.processEvents()
    shots["review-block.png"] = review.grab()

    for name, pixmap in shots.items():
        pixmap.save(str(out / name))
        print(f"wrote {out / name}")
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

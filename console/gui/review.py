"""Review of a session file: step through its trials, see a block's trajectories, the skill plots.

Works on any file :func:`sessions.session_file.read_session` can read, also one cut off by a
crash (its problems are listed). Trials are the completed ones, numbered as in the session
(an interrupted attempt, which the runner repeats, is left out). The "Block" tab draws every
trajectory of one block on the grid, coloured by target, like the paper's gameplay-trajectory
figure; the "Skill" tab shows the live session's plots for the whole file. "Save report..."
writes the file's HTML report (:mod:`sessions.session_report`) into a chosen folder, in a
worker thread so the window stays responsive.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QFileDialog, QHBoxLayout, QLabel, QMainWindow,
                               QPushButton, QSpinBox, QTabWidget, QVBoxLayout, QWidget)

from core.errors import SessionFileError
from core.game import HALF_SQUARE, TARGETS, TIMEOUT_S, WINDOW
from console.gui.plots import LivePlots, SkillSeries, target_name
from console.gui.workers import run_in_worker
from sessions.completed_trials import CompletedTrial, completed_trials
from sessions.session_file import read_session
from sessions.session_report import write_report

TARGET_COLORS = ("#1f77b4", "#2ca02c", "#9467bd", "#d62728")


def _grid_plot() -> pg.PlotWidget:
    """A 5 x 5 game grid with the four target squares outlined."""
    plot = pg.PlotWidget(background="w")
    plot.setAspectLocked(True)
    plot.setXRange(-0.3, WINDOW + 0.3)
    plot.setYRange(-0.3, WINDOW + 0.3)
    for i in range(int(WINDOW) + 1):
        plot.plot([i, i], [0, WINDOW], pen=pg.mkPen("#dddddd"))
        plot.plot([0, WINDOW], [i, i], pen=pg.mkPen("#dddddd"))
    for k, (x, y) in enumerate(TARGETS):
        plot.plot(*_square(x, y), pen=pg.mkPen(TARGET_COLORS[k], width=1))
    return plot


def _square(x, y):
    h = HALF_SQUARE
    return [x - h, x + h, x + h, x - h, x - h], [y - h, y - h, y + h, y + h, y - h]


class ReviewWindow(QMainWindow):
    """A window on one session file; ``open_file`` loads another."""

    def __init__(self, path: str | Path | None = None, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Curriculum Console: review")
        self.data = None
        self.trials: list[CompletedTrial] = []
        self.header = QLabel("Open a session file to review it.")
        self.header.setWordWrap(True)
        self.header.setTextInteractionFlags(Qt.TextSelectableByMouse)
        open_button = QPushButton("Open session file...")
        open_button.clicked.connect(self._browse)
        self.report_button = QPushButton("Save report...")
        self.report_button.setToolTip("write an HTML page with figures a reviewer can read in any browser")
        self.report_button.setEnabled(False)
        self.report_button.clicked.connect(self._choose_report_folder)
        self.report_status = QLabel()
        self.report_status.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.path: Path | None = None

        # trial by trial
        self.trial_spin = QSpinBox()
        self.trial_spin.setPrefix("trial ")
        self.trial_spin.setMinimum(1)
        self.trial_spin.valueChanged.connect(self.show_trial)
        self.prev_button = QPushButton("< Previous")
        self.next_button = QPushButton("Next >")
        self.prev_button.clicked.connect(lambda: self.trial_spin.setValue(self.trial_spin.value() - 1))
        self.next_button.clicked.connect(lambda: self.trial_spin.setValue(self.trial_spin.value() + 1))
        self.trial_plot = _grid_plot()
        self.target_square = self.trial_plot.plot(pen=pg.mkPen("#2ca02c", width=3))
        self.path_curve = self.trial_plot.plot(pen=pg.mkPen("#1f77b4", width=2))
        self.start_point = self.trial_plot.plot(pen=None, symbol="o", symbolBrush="k", symbolSize=9)
        self.end_point = self.trial_plot.plot(pen=None, symbol="x", symbolPen="#d62728", symbolSize=11)
        self.metrics = QLabel()
        self.metrics.setWordWrap(True)
        self.metrics.setTextInteractionFlags(Qt.TextSelectableByMouse)
        step = QHBoxLayout()
        step.addWidget(self.prev_button)
        step.addWidget(self.trial_spin)
        step.addWidget(self.next_button)
        step.addStretch(1)
        trial_tab = QWidget()
        tl = QVBoxLayout(trial_tab)
        tl.addLayout(step)
        body = QHBoxLayout()
        body.addWidget(self.trial_plot, 2)
        body.addWidget(self.metrics, 1)
        tl.addLayout(body, 1)

        # one block's trajectories
        self.block_choice = QComboBox()
        self.block_choice.currentIndexChanged.connect(self.show_block)
        self.block_plot = _grid_plot()
        self.block_plot.addLegend(offset=(5, 5))
        self.block_curves: list = []
        self.block_info = QLabel()
        block_tab = QWidget()
        bl = QVBoxLayout(block_tab)
        row = QHBoxLayout()
        row.addWidget(QLabel("Block"))
        row.addWidget(self.block_choice)
        row.addWidget(self.block_info, 1)
        bl.addLayout(row)
        bl.addWidget(self.block_plot, 1)

        self.skill = LivePlots()
        self.tabs = QTabWidget()
        self.tabs.addTab(trial_tab, "Trials")
        self.tabs.addTab(block_tab, "Block trajectories")
        self.tabs.addTab(self.skill, "Skill")

        central = QWidget()
        layout = QVBoxLayout(central)
        top = QHBoxLayout()
        top.addWidget(self.header, 1)
        top.addWidget(open_button)
        top.addWidget(self.report_button)
        layout.addLayout(top)
        layout.addWidget(self.report_status)
        layout.addWidget(self.tabs, 1)
        self.setCentralWidget(central)
        self.resize(1100, 760)
        if path is not None:
            self.open_file(path)

    def _browse(self):
        path, _ = QFileDialog.getOpenFileName(self, "Open session file", "", "Session files (*.h5)")
        if path:
            self.open_file(path)

    def open_file(self, path) -> bool:
        """Load ``path``; a file that cannot be read is reported in the header, and the
        review shown before stays."""
        try:
            data = read_session(path)
            trials, notes = completed_trials(data)
            series = SkillSeries.from_session(data)
        except SessionFileError as exc:
            self.header.setStyleSheet("color: #b00000; font-weight: bold")
            self.header.setText(str(exc))
            return False
        except Exception as exc:  # noqa: BLE001 - a damaged file is named, the review stays
            self.header.setStyleSheet("color: #b00000; font-weight: bold")
            self.header.setText(f"{Path(path).name} cannot be shown ({type(exc).__name__}: {exc}); "
                                "`curriculum-console inspect` lists what it holds.")
            return False
        self.data = data
        self.path = Path(path)
        self.report_button.setEnabled(True)
        self.trials = trials
        a = data.attrs
        problems = "".join(f"<br><span style='color:#b00000'>{p}</span>" for p in data.problems + notes)
        self.header.setStyleSheet("")
        self.header.setText(
            f"<b>{Path(path).name}</b>: participant {a.get('participant', '?')}, curriculum "
            f"{a.get('curriculum', '?')}, glove {a.get('glove', '?')}, seed {a.get('seed', '?')}, "
            f"status <b>{a.get('status', '?')}</b>; {len(self.trials)} completed trials{problems}")
        self.setWindowTitle(f"Curriculum Console: review of {Path(path).name}")
        n = len(self.trials)
        self.trial_spin.blockSignals(True)
        self.trial_spin.setMaximum(max(n, 1))
        self.trial_spin.setValue(1)
        self.trial_spin.blockSignals(False)
        self.trial_spin.setEnabled(n > 0)
        self.block_choice.blockSignals(True)
        self.block_choice.clear()
        for b in sorted({t.block for t in self.trials}):
            self.block_choice.addItem(f"{b + 1}", b)
        self.block_choice.blockSignals(False)
        self.show_trial(1)
        self.show_block()
        self.skill.show_series(series)
        return True

    def _choose_report_folder(self) -> None:
        start = str(self.path.with_name(self.path.stem + "-report")) if self.path else ""
        folder = QFileDialog.getExistingDirectory(self, "Folder for the session report", start)
        if folder:
            self.save_report(folder)

    def save_report(self, folder):
        """Write the report of the open file into ``folder`` in a worker; the status line says
        when it is written (or why not). Returns the worker."""
        self.report_button.setEnabled(False)
        self.report_status.setStyleSheet("")
        self.report_status.setText(f"writing the report into {folder} ...")
        return run_in_worker(write_report, self.path, folder, name="session report",
                             on_result=self._report_written, on_error=self._report_failed)

    def _report_written(self, page) -> None:
        self.report_button.setEnabled(self.path is not None)
        self.report_status.setText(f"report written: {page} (open it in a browser)")

    def _report_failed(self, line: str) -> None:
        self.report_button.setEnabled(self.path is not None)
        self.report_status.setStyleSheet("color: #b00000; font-weight: bold")
        self.report_status.setText(f"report not written: {line}")

    def show_trial(self, number: int) -> None:
        """Show trial ``number`` (1-based) on the grid with its metrics and estimates."""
        self.prev_button.setEnabled(number > 1)
        self.next_button.setEnabled(number < len(self.trials))
        if not self.trials:
            self.metrics.setText("This file holds no completed trial.")
            for item in (self.path_curve, self.start_point, self.end_point, self.target_square):
                item.setData([], [])
            return
        t = self.trials[number - 1]
        tx, ty = TARGETS[t.target]
        self.target_square.setData(*_square(tx, ty))
        self.target_square.setPen(pg.mkPen("#d62728" if t.duration > TIMEOUT_S else "#2ca02c", width=3))
        self.path_curve.setData(t.x[:, 0], t.x[:, 1])
        sx, sy = TARGETS[t.start]
        self.start_point.setData([sx], [sy])
        if len(t.x):
            self.end_point.setData(t.x[-1:, 0], t.x[-1:, 1])
        else:
            self.end_point.setData([], [])
        lines = [f"<b>Trial {t.k + 1}</b> (block {t.block + 1})",
                 f"from target {target_name(t.start)} to target {target_name(t.target)}",
                 f"duration {t.duration:.2f} s, {'captured' if t.captured else 'not captured'}",
                 f"RE {t.re:.3f} units, SoT {t.sot:.3f}, score {t.score}",
                 f"{len(t.x)} samples"]
        lines += self._extras(t.k, t.order)
        self.metrics.setText("<br>".join(lines))

    def _extras(self, k: int, order: int) -> list[str]:
        """Estimate, truth and decision lines of trial ``k`` (the ``order``-th completed one)
        when the file has them."""
        out = []
        est = self.data.tables.get("estimates", {})
        readable = all(c in est for c in ("trial", "fme_mean", "fme_lo", "fme_hi", "ess"))
        hits = np.flatnonzero(est["trial"] == k) if readable else []
        if len(hits):
            i = hits[-1]
            out.append(f"FME estimate {est['fme_mean'][i]:.3f} (90 % band {est['fme_lo'][i]:.3f} to "
                       f"{est['fme_hi'][i]:.3f}), ESS {est['ess'][i]:.0f}")
        else:
            out.append("no skill estimate for this trial")
        truth = self.data.tables.get("truth", {})
        if order < len(truth.get("fme", [])):
            out.append(f"true FME (simulated participant) {truth['fme'][order]:.3f}")
        dec = self.data.tables.get("decisions", {})
        readable = all(c in dec for c in ("trial", "candidates", "probabilities", "fallback", "chosen",
                                          "planning_ms", "waited_ms"))
        hits = np.flatnonzero(dec["trial"] == k) if readable else []
        if len(hits):
            i = hits[-1]
            m = int((dec["candidates"][i] >= 0).sum())
            probs = ", ".join(f"{c + 1}: {p:.2f}" for c, p in zip(dec["candidates"][i][:m], dec["probabilities"][i][:m]))
            fallback = " (fallback: random)" if dec["fallback"][i] else ""
            out.append(f"decision: target {int(dec['chosen'][i]) + 1} chosen{fallback}; probabilities {probs}; "
                       f"planning {dec['planning_ms'][i]:.0f} ms, waited {dec['waited_ms'][i]:.0f} ms")
        return out

    def show_block(self, *_args) -> None:
        """Draw every trajectory of the chosen block, coloured by its target."""
        for curve in self.block_curves:
            self.block_plot.removeItem(curve)
        self.block_curves = []
        self.block_plot.plotItem.legend.clear()
        block = self.block_choice.currentData()
        if block is None:
            self.block_info.setText("no trials")
            return
        trials = [t for t in self.trials if t.block == block]
        seen = set()
        for t in trials:
            name = None if t.target in seen else f"to target {target_name(t.target)}"
            seen.add(t.target)
            curve = self.block_plot.plot(t.x[:, 0], t.x[:, 1], name=name,
                                         pen=pg.mkPen(TARGET_COLORS[t.target], width=1.5))
            self.block_curves.append(curve)
        self.block_info.setText(f"{len(trials)} trajectories")

"""Live skill plots (pyqtgraph), updated once per trial, and the same plots for a saved file.

Five plots: the FME estimate with its 90 % band (and the simulated participant's true FME),
with a co-adapted filter (``[estimator] coadapt``) the posterior of the participant's learning
rate gamma beside it (mean and 90 % band per trial);
the estimated W_hat entries that drive the cursor (mean +- sd of the particle cloud, per
trial; true values when simulated); RE per trial with its running mean; SoT per trial with the
running mean of each trial's target pair (the quantity the heuristic curriculum ranks); the
last decision's candidates with their probabilities and Q values.

All data live in :class:`SkillSeries`; the live session appends to it (``add_*``), a review
fills it from the file (:meth:`SkillSeries.from_session`), and :meth:`LivePlots.redraw` turns
it into plot data, so the two paths draw the same thing.

Cost: a trial brings three pieces of news (trial, decision, estimate) within a few tens of
milliseconds; they are coalesced (``COALESCE_MS`` later), and the plots are drawn without
antialiasing (:func:`console.gui.app.make_app`), which keeps a redraw and repaint of a full
480-trial session near 40 ms on the GUI thread instead of about 150 ms. During a session that
redraw is staged: one plot at a time, so that the game view, painted by the same thread at
60 Hz, never waits for more than one plot's update (issue 14). In a session the panel paces the
parts by its display frames (:meth:`LivePlots.follow_frames`): a part starts right after a
frame's game update, one every ``FRAMES_PER_PART`` frames, so that its redraw and repaint have a
frame to themselves instead of landing at any phase of the frame (on its own timer, one per
``STAGE_MS``, two parts and their repaints could fall between two game frames). A review and the
end of a session draw everything at once (:meth:`LivePlots.flush`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer

from core.filter.coadapt import PARAM_NAMES
from core.game import TARGETS
from sessions.completed_trials import completed_trials

GAMMA = PARAM_NAMES.index("gamma")  #: column of gamma in /estimates/params_*

#: The W_hat entries that carry the cursor axes (W = [[0,1,0,0],[0,0,1,0]] after calibration).
CURSOR_ENTRIES = ((0, 1), (1, 2))
COLORS = ("#1f77b4", "#d62728")
COALESCE_MS = 40  #: news of one trial arriving within this is drawn once
STAGE_MS = 16  #: without a frame clock, one plot is redrawn per this interval (about a frame)
FRAMES_PER_PART = 2  #: with a frame clock (follow_frames), one plot every this many frames
#: The trial axes end at the next multiple of this above the last trial, the value axes on
#: round steps (:func:`y_extent`), and the left axes have a fixed width (px): an axis whose
#: range or width changes lays out its ticks again and repaints its plot, or with a new width
#: every plot of the layout (up to 28 ms a repaint under load in training, when the axes
#: followed every trial's data and the left axes their tick labels' width).
X_STEP = 50
AXIS_WIDTH = 52
TRUE = "#ff7f0e"


def target_name(k: int) -> str:
    """A target as the experimenter reads it: its number (1-4) and centre."""
    x, y = TARGETS[k]
    return f"{k + 1} ({x:g}, {y:g})"


@dataclass
class SkillSeries:
    """Per-trial data for the plots; trial indices ``k`` count completed training trials."""

    k: list = field(default_factory=list)
    re: list = field(default_factory=list)
    sot: list = field(default_factory=list)
    pair: list = field(default_factory=list)
    true_k: list = field(default_factory=list)
    true_fme: list = field(default_factory=list)
    true_w_hat: list = field(default_factory=list)
    est_k: list = field(default_factory=list)
    fme_mean: list = field(default_factory=list)
    fme_lo: list = field(default_factory=list)
    fme_hi: list = field(default_factory=list)
    w_mean: list = field(default_factory=list)
    w_std: list = field(default_factory=list)
    gamma_k: list = field(default_factory=list)  # trials whose estimate has a parameter posterior
    gamma_mean: list = field(default_factory=list)
    gamma_lo: list = field(default_factory=list)
    gamma_hi: list = field(default_factory=list)
    decision: tuple | None = None  # (k, chosen, candidates, probabilities, q_values, planning_ms)

    def add_trial(self, news) -> None:
        """A finished trial (a :class:`sessions.events.TrialFinished`)."""
        s = news.summary
        self.k.append(s.index)
        self.re.append(s.re)
        self.sot.append(s.sot)
        self.pair.append((s.start, s.target))
        if news.true_fme is not None:
            self.true_k.append(s.index)
            self.true_fme.append(news.true_fme)
            self.true_w_hat.append(np.asarray(news.true_w_hat))

    def add_estimate(self, k: int, row: dict) -> None:
        self.est_k.append(k)
        self.fme_mean.append(row["fme_mean"])
        self.fme_lo.append(row["fme_lo"])
        self.fme_hi.append(row["fme_hi"])
        self.w_mean.append(np.asarray(row["w_hat_mean"]))
        self.w_std.append(np.asarray(row.get("w_hat_std", np.full((2, 4), np.nan))))
        if "params_mean" in row:  # a co-adapted filter's estimate
            self.gamma_k.append(k)
            self.gamma_mean.append(float(row["params_mean"][GAMMA]))
            self.gamma_lo.append(float(row["params_lo"][GAMMA]))
            self.gamma_hi.append(float(row["params_hi"][GAMMA]))

    def set_decision(self, k, decision, planning_ms) -> None:
        self.decision = (k, decision.chosen, tuple(decision.candidates), tuple(decision.probabilities),
                         tuple(decision.q_values) or tuple(np.nan for _ in decision.candidates),
                         planning_ms)

    def sot_pair_mean(self) -> np.ndarray:
        """For each trial, the mean SoT of its (start, target) pair over trials up to it."""
        sums, counts, out = {}, {}, []
        for pair, value in zip(self.pair, self.sot):
            sums[pair] = sums.get(pair, 0.0) + value
            counts[pair] = counts.get(pair, 0) + 1
            out.append(sums[pair] / counts[pair])
        return np.array(out)

    @classmethod
    def from_session(cls, data) -> "SkillSeries":
        """The series of a :class:`sessions.session_file.SessionData` (interrupted trials,
        which the runner repeats, are left out as in the live view)."""
        series = cls()
        for trial in completed_trials(data, samples=False)[0]:
            series.k.append(trial.order)
            series.re.append(trial.re)
            series.sot.append(trial.sot)
            series.pair.append((trial.start, trial.target))
        truth = data.tables.get("truth", {})
        for k, (fme, w_hat) in enumerate(zip(truth.get("fme", []), truth.get("w_hat", []))):
            series.true_k.append(k)
            series.true_fme.append(float(fme))
            series.true_w_hat.append(w_hat)
        est = data.tables.get("estimates", {})
        for i, k in enumerate(est.get("trial", [])):
            series.add_estimate(int(k), {c: v[i] for c, v in est.items() if c != "trial"})
        dec = data.tables.get("decisions", {})
        needed = ("trial", "chosen", "candidates", "probabilities", "q_values", "planning_ms")
        if all(c in dec for c in needed) and len(dec["trial"]):
            cand = dec["candidates"][-1]
            m = int((cand >= 0).sum())
            series.decision = (int(dec["trial"][-1]), int(dec["chosen"][-1]), tuple(int(c) for c in cand[:m]),
                               tuple(dec["probabilities"][-1][:m]), tuple(dec["q_values"][-1][:m]),
                               float(dec["planning_ms"][-1]))
        return series


def x_extent(n: int) -> int:
    """The right end of a trial axis showing trials 0 to ``n - 1``: the next multiple of
    :data:`X_STEP` above them."""
    return X_STEP * (max(n - 1, 0) // X_STEP + 1)


def y_extent(lo: float, hi: float) -> tuple[float, float]:
    """A value axis holding ``lo`` to ``hi``, its ends on multiples of a round step: the
    smallest of 1, 2 or 5 x 10^n that fits at most 20 times into the largest magnitude of the
    data. It changes only when the data cross a step, not with every trial."""
    magnitude = max(abs(lo), abs(hi), hi - lo)
    if magnitude == 0.0:
        return -1.0, 1.0
    decade = 10.0 ** np.floor(np.log10(magnitude))
    step = next(decade * f for f in (0.1, 0.2, 0.5, 1.0) if magnitude / (decade * f) <= 20)
    a, b = np.floor(lo / step) * step, np.ceil(hi / step) * step
    return float(a), float(b if b > a else a + step)


def _band(color):
    """Two invisible curves and the filled band between them."""
    lo_curve = pg.PlotDataItem(pen=pg.mkPen(None))
    hi_curve = pg.PlotDataItem(pen=pg.mkPen(None))
    fill = pg.FillBetweenItem(lo_curve, hi_curve, brush=pg.mkBrush(color + "40"))
    return lo_curve, hi_curve, fill


def _fix_axes(plot) -> None:
    """The left axis: plain numbers (FME 0.9, not 900 x 0.001) and :data:`AXIS_WIDTH`; the
    axes no longer follow the data (:meth:`LivePlots._show_range` sets them)."""
    plot.getAxis("left").enableAutoSIPrefix(False)
    plot.getAxis("left").setWidth(AXIS_WIDTH)
    plot.disableAutoRange()


class LivePlots(pg.GraphicsLayoutWidget):
    """The experimenter's skill plots. ``estimator``: whether the session has a skill
    estimator (without one the estimate plots say so instead of staying silently empty)."""

    def __init__(self, estimator: bool = True, parent=None):
        super().__init__(parent)
        self.setBackground("w")
        self.series = SkillSeries()
        self.fme_plot = self.addPlot(row=0, col=0, title="Skill: FME estimate (90 % band)")
        self.fme_plot.addLegend(offset=(-5, 5))
        self.fme_lo, self.fme_hi, fill = _band(COLORS[0])
        self.fme_plot.addItem(self.fme_lo)
        self.fme_plot.addItem(self.fme_hi)
        self.fme_plot.addItem(fill)
        self.fme_mean = self.fme_plot.plot(pen=pg.mkPen(COLORS[0], width=2), name="estimate")
        self.fme_true = self.fme_plot.plot(pen=pg.mkPen(TRUE, width=2, style=Qt.DashLine), name="true")
        self.fme_plot.setLabel("bottom", "trial")
        self.fme_plot.setLabel("left", "FME")

        self.w_plot = self.addPlot(row=0, col=1, title="Skill belief: W_hat cursor entries, mean +- sd")
        self.w_plot.addLegend(offset=(-5, 5))
        self.w_mean, self.w_err, self.w_true = [], [], []
        for (i, j), color in zip(CURSOR_ENTRIES, COLORS):
            self.w_mean.append(self.w_plot.plot(pen=pg.mkPen(color, width=2), name=f"W_hat[{i},{j}]"))
            err = pg.ErrorBarItem(x=np.zeros(0), y=np.zeros(0), height=np.zeros(0), pen=pg.mkPen(color + "80"))
            self.w_plot.addItem(err)
            self.w_err.append(err)
            self.w_true.append(self.w_plot.plot(pen=pg.mkPen(color, width=1, style=Qt.DashLine),
                                                name=f"true [{i},{j}]"))
        self.w_plot.setLabel("bottom", "trial")
        self.gamma_plot = None  # beside the FME plot once an estimate has a parameter posterior
        self.no_estimator = []
        if not estimator:
            for plot in (self.fme_plot, self.w_plot):
                text = pg.TextItem("no skill estimator in this session:\nestimates stay empty",
                                   color="#a00", anchor=(0, 0))
                plot.addItem(text)
                text.setPos(0, 1.0)
                self.no_estimator.append(text)

        self.re_plot = self.addPlot(row=1, col=0, title="Reach error (RE) per trial")
        self.re_plot.addLegend(offset=(-5, 5))
        self.re_points = self.re_plot.plot(pen=None, symbol="o", symbolSize=5, symbolBrush=COLORS[0], name="RE")
        self.re_mean = self.re_plot.plot(pen=pg.mkPen("k", width=2), name="running mean")
        self.re_plot.setLabel("bottom", "trial")
        self.re_plot.setLabel("left", "RE (units)")

        self.sot_plot = self.addPlot(row=1, col=1, title="Straightness (SoT) per trial")
        self.sot_plot.addLegend(offset=(-5, 5))
        self.sot_points = self.sot_plot.plot(pen=None, symbol="o", symbolSize=5, symbolBrush=COLORS[1], name="SoT")
        self.sot_pair = self.sot_plot.plot(pen=pg.mkPen("k", width=1), name="mean of its target pair")
        self.sot_plot.setLabel("bottom", "trial")

        self.decision_plot = self.addPlot(row=2, col=0, colspan=2, title="Last decision: no decision yet")
        self.decision_bars = pg.BarGraphItem(x=[], height=[], width=0.6, brush=COLORS[0])
        self.decision_plot.addItem(self.decision_bars)
        self.decision_plot.setLabel("left", "probability")
        self.decision_plot.getAxis("bottom").setTicks(
            [[(k + 1, f"target {target_name(k)}") for k in range(len(TARGETS))]])
        self.decision_labels: list[pg.TextItem] = []
        for plot in (self.fme_plot, self.w_plot, self.re_plot, self.sot_plot, self.decision_plot):
            _fix_axes(plot)
        self._ranges = {}  # plot -> its axes' (x end, y range) now
        self._painted = False
        for plot in (self.fme_plot, self.w_plot, self.re_plot, self.sot_plot):
            self._show_range(plot, ())
        self.ci.layout.setRowStretchFactor(0, 3)
        self.ci.layout.setRowStretchFactor(1, 3)
        self.ci.layout.setRowStretchFactor(2, 2)
        self._dirty = set()
        self._coalesce = QTimer(self)
        self._coalesce.setSingleShot(True)
        self._coalesce.setInterval(COALESCE_MS)
        self._coalesce.timeout.connect(self._stage)
        self._staged: list = []  # the plot updates still to draw, one per STAGE_MS
        self._stager = QTimer(self)
        self._stager.setInterval(STAGE_MS)
        self._stager.timeout.connect(self._draw_next)
        self._frames = None  # frames counted since follow_frames, None: the own timer paces

    def follow_frames(self) -> None:
        """Pace the staged parts by the caller's display frames: it calls :meth:`frame` once
        per frame, right after handing the game view its state, instead of this widget's timer."""
        self._stager.stop()
        self._frames = 0

    def frame(self) -> None:
        """A display frame's poll has handed the game view its state, which painted it if it
        changed (:meth:`follow_frames`): every ``FRAMES_PER_PART``-th frame, the next staged
        part is drawn now (its repaint follows at the event loop's next turn, within the frame)."""
        self._frames += 1
        if self._staged and self._frames % FRAMES_PER_PART == 0:
            self._draw_next()

    def paintEvent(self, event) -> None:  # noqa: N802 - Qt API
        """After the first paint, give the decision plot its fixed ranges: pyqtgraph repaints
        the whole widget at the first change after its first paint (up to 40 ms under load; I
        did not find why), and this way that repaint comes now, not at a session's first
        trial, where the game view lost two frames to it."""
        super().paintEvent(event)
        if not self._painted:
            self._painted = True
            QTimer.singleShot(0, self._set_decision_ranges)

    def _set_decision_ranges(self) -> None:
        self.decision_plot.setYRange(0, 1.45)
        self.decision_plot.setXRange(0.4, len(TARGETS) + 0.6)

    # -- feeding ------------------------------------------------------------------------------
    def add_trial(self, news) -> None:
        self.series.add_trial(news)
        self._later("series")

    def add_estimate(self, event) -> None:
        """A :class:`sessions.events.EstimateReady`."""
        self.series.add_estimate(event.trial, event.row)
        self._later("series")

    def show_decision(self, event) -> None:
        """A :class:`sessions.events.DecisionMade`."""
        self.series.set_decision(event.trial, event.decision, event.planning_ms)
        self._later("decision")

    def close(self) -> bool:
        """Stop drawing, then close. pyqtgraph's close deletes the plots' items at once, while
        a staged part or coalesced news may still be due: drawn after it, they would touch
        deleted items (and news that come later are dropped, see :meth:`_later`)."""
        self._coalesce.stop()
        self._stager.stop()
        self._staged = []
        self._dirty = set()
        return super().close()

    def _later(self, what: str) -> None:
        if self.closed:  # nothing left to draw on
            return
        self._dirty.add(what)
        if not self._coalesce.isActive():
            self._coalesce.start()

    def _parts(self, dirty) -> list:
        """The drawing steps of the ``dirty`` news, one plot each."""
        return ([self._draw_fme, self._draw_w, self._draw_re, self._draw_sot] if "series" in dirty else []) \
            + ([self.redraw_decision] if "decision" in dirty else [])

    def _stage(self) -> None:
        """The coalesced news of a trial, drawn one plot per STAGE_MS (the live path)."""
        dirty, self._dirty = self._dirty, set()
        for part in self._parts(dirty):
            if part not in self._staged:
                self._staged.append(part)
        if self._staged and self._frames is None and not self._stager.isActive():
            self._draw_next()
            self._stager.start()

    def _draw_next(self) -> None:
        if self._staged:
            self._staged.pop(0)()
        if not self._staged:
            self._stager.stop()

    def flush(self) -> None:
        """Draw every piece of news not drawn yet, now (the end of a session)."""
        self._coalesce.stop()
        self._stager.stop()
        dirty, self._dirty = self._dirty, set()
        parts = self._staged + [p for p in self._parts(dirty) if p not in self._staged]
        self._staged = []
        for part in parts:
            part()

    def show_series(self, series: SkillSeries) -> None:
        """Replace everything by ``series`` (a review of a file)."""
        self.series = series
        for text in self.no_estimator:
            text.setVisible(not series.est_k)
        self.redraw()
        self.redraw_decision()

    # -- drawing ------------------------------------------------------------------------------
    def redraw(self) -> None:
        """Every series plot from :attr:`series`."""
        self._draw_fme()
        self._draw_w()
        self._draw_re()
        self._draw_sot()

    def _draw_re(self) -> None:
        s = self.series
        k = np.asarray(s.k, dtype=float)
        re = np.asarray(s.re, dtype=float)
        self.re_points.setData(k, re)
        if len(k):
            self.re_mean.setData(k, np.cumsum(re) / np.arange(1, len(k) + 1))
        self._show_range(self.re_plot, k, re)

    def _draw_sot(self) -> None:
        s = self.series
        k = np.asarray(s.k, dtype=float)
        sot = np.asarray(s.sot, dtype=float)
        if len(k):
            self.sot_pair.setData(k, s.sot_pair_mean())
        self.sot_points.setData(k, sot)
        self._show_range(self.sot_plot, k, sot)

    def _draw_fme(self) -> None:
        s = self.series
        tk = np.asarray(s.true_k, dtype=float)
        self.fme_true.setData(tk, np.asarray(s.true_fme))
        ek = np.asarray(s.est_k, dtype=float)
        self.fme_mean.setData(ek, np.asarray(s.fme_mean))
        self.fme_lo.setData(ek, np.asarray(s.fme_lo))
        self.fme_hi.setData(ek, np.asarray(s.fme_hi))
        self._show_range(self.fme_plot, np.concatenate([ek, tk]), s.true_fme, s.fme_mean, s.fme_lo, s.fme_hi)

    def _draw_w(self) -> None:
        s = self.series
        tk = np.asarray(s.true_k, dtype=float)
        shown = []
        for line, (i, j) in zip(self.w_true, CURSOR_ENTRIES):
            true = np.array([w[i, j] for w in s.true_w_hat])
            line.setData(tk, true)
            shown.append(true)
        ek = np.asarray(s.est_k, dtype=float)
        for line, err, (i, j) in zip(self.w_mean, self.w_err, CURSOR_ENTRIES):
            mean = np.array([w[i, j] for w in s.w_mean])
            sd = np.array([w[i, j] for w in s.w_std])
            line.setData(ek, mean)
            ok = np.isfinite(sd)
            err.setData(x=ek[ok], y=mean[ok], height=2 * sd[ok])
            shown += [mean, mean[ok] - sd[ok], mean[ok] + sd[ok]]
        self._show_range(self.w_plot, np.concatenate([ek, tk]), *shown)
        if s.gamma_k:
            if self.gamma_plot is None:
                self._add_gamma_plot()
            gk = np.asarray(s.gamma_k, dtype=float)
            self.gamma_mean.setData(gk, np.asarray(s.gamma_mean))
            self.gamma_lo.setData(gk, np.asarray(s.gamma_lo))
            self.gamma_hi.setData(gk, np.asarray(s.gamma_hi))
            self._show_range(self.gamma_plot, gk, s.gamma_mean, s.gamma_lo, s.gamma_hi)

    def _show_range(self, plot, k, *values) -> None:
        """Set ``plot``'s axes to :func:`x_extent` of the trial numbers ``k`` and
        :func:`y_extent` of the finite ``values``, when they changed."""
        x_end = x_extent(int(np.max(k)) + 1 if len(k) else 0)
        y = np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in values]) if values else np.zeros(0)
        y = y[np.isfinite(y)]
        y_range = y_extent(float(y.min()), float(y.max())) if len(y) else None
        if self._ranges.get(plot) != (x_end, y_range):
            self._ranges[plot] = (x_end, y_range)
            plot.setXRange(0, x_end, padding=0.02)
            if y_range is not None:
                plot.setYRange(*y_range, padding=0.02)

    def _add_gamma_plot(self) -> None:
        """The co-adapted filter's learning rate: posterior mean of gamma and its 90 % band."""
        self.gamma_plot = self.addPlot(row=0, col=2, title="Learner: gamma posterior (90 % band)")
        self.gamma_plot.addLegend(offset=(-5, 5))
        self.gamma_lo, self.gamma_hi, fill = _band(COLORS[0])
        for item in (self.gamma_lo, self.gamma_hi, fill):
            self.gamma_plot.addItem(item)
        self.gamma_mean = self.gamma_plot.plot(pen=pg.mkPen(COLORS[0], width=2), name="gamma, mean")
        self.gamma_plot.setLabel("bottom", "trial")
        self.gamma_plot.setLabel("left", "gamma (1/s per (rad/s)^2)")
        _fix_axes(self.gamma_plot)

    def redraw_decision(self) -> None:
        for text in self.decision_labels:
            self.decision_plot.removeItem(text)
        self.decision_labels = []
        d = self.series.decision
        if d is None:
            self.decision_bars.setOpts(x=[], height=[])
            self.decision_plot.setTitle("Last decision: no decision yet")
            return
        k, chosen, candidates, probabilities, q_values, planning_ms = d
        x = np.array(candidates, dtype=float) + 1
        self.decision_bars.setOpts(x=x, height=np.asarray(probabilities, dtype=float))
        for c, p, q in zip(candidates, probabilities, q_values):
            text = pg.TextItem(f"p {p:.2f}\nQ {q:.3g}" if np.isfinite(q) else f"p {p:.2f}\nQ n/a",
                               color="k", anchor=(0.5, 1))
            text.setPos(c + 1, p + 0.02)
            self.decision_plot.addItem(text)
            self.decision_labels.append(text)
        planning = f", planned in {planning_ms:.0f} ms" if np.isfinite(planning_ms) else ""
        self.decision_plot.setTitle(f"Decision for trial {k + 1}: target {target_name(chosen)} chosen "
                                    f"among {', '.join(str(c + 1) for c in candidates)}{planning}")

"""A session report a reviewer reads in any browser: one HTML page and its PNG figures.

``write_report(FILE, DIR)`` reads a session file (complete, interrupted or damaged: what it
holds is reported, what it lacks is said) and writes ``DIR/report.html`` with

- the session: participant (pseudonym), curriculum, glove, status, and the file's problems;
- the protocol and the configuration (the protocol table, and the whole resolved TOML);
- the calibration's quality: per posture its samples, how still it was held (joint RMS around
  the median, rad, against ``calibration.hold_tol_rad``) and where its mean lands on the game
  grid; the variance the 4 synergies explain; figure ``calibration.png``;
- the FME estimate per trial with its 90 % band (and the simulated participant's true FME),
  figure ``skill.png``;
- RE and SoT per trial, figure ``performance.png``;
- the curriculum's decisions: targets chosen, planning and waiting times, fallbacks, figure
  ``decisions.png``;
- the events (glove faults, fallbacks, pauses, breaks, warnings, errors);
- every trial in a table.

Figures are drawn with matplotlib's object API (no pyplot, no GUI backend), so the GUI can
write a report from its own process. Times in the page are seconds since the first glove sample.
"""
from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from core.calibration import hold_rms
from core.errors import ConsoleError
from core.game import HALF_SQUARE, TARGETS, WINDOW, target_index
from sessions.session_file import SessionData, read_session

REPORT = "report.html"
TARGET_COLORS = ("#1f77b4", "#2ca02c", "#9467bd", "#d62728")  #: one colour per target
FAULTS = ("disconnect", "reconnect", "interrupted", "warning", "error", "aborted", "estimator")

_CSS = """
body { font-family: sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .6em 0; } td, th { border: 1px solid #ccc; padding: .2em .6em; }
th { background: #f2f2f2; text-align: left; } td.n { text-align: right; font-variant-numeric: tabular-nums; }
.warn { color: #b00000; font-weight: bold; } .fault td { background: #fff0f0; }
img { max-width: 100%; } pre { background: #f6f6f6; padding: .8em; overflow-x: auto; }
.muted { color: #777; }
"""


class ReportError(ConsoleError):
    """The report cannot be written where asked."""


def _e(value) -> str:
    return html.escape(str(value))


def _table(header, rows, classes=None) -> str:
    """An HTML table; ``header`` None for a key-value table; ``classes``: a CSS class per row."""
    head = "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>" if header else ""
    body = []
    for i, row in enumerate(rows):
        cls = f' class="{classes[i]}"' if classes and classes[i] else ""
        cells = "".join(f'<td class="n">{_e(c)}</td>' if isinstance(c, (int, float, np.number))
                        else f"<td>{_e(c)}</td>" for c in row)
        body.append(f"<tr{cls}>{cells}</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _figure(width=9.0, height=3.6):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=110, layout="constrained")


def _block_lines(ax, trials: dict) -> None:
    """Vertical lines at the first trial of each block after the first."""
    blocks = trials["block"]
    for i in np.flatnonzero(np.diff(blocks) != 0) + 1:
        ax.axvline(trials["trial"][i] + 1, color="#bbbbbb", lw=0.8, zorder=0)


# --- the sections -----------------------------------------------------------------------------

def _session_section(d: SessionData) -> str:
    a = d.attrs
    keys = ["participant", "curriculum", "glove", "model", "seed", "status", "created_utc",
            "software_version"] + (["resumed_from"] if "resumed_from" in a else [])
    rows = [(k, a.get(k, "missing")) for k in keys]
    out = ["<h2>Session</h2>", _table(None, rows)]
    if a.get("status") == "running":
        out.append("<p class='warn'>The session did not finish (the process was killed or crashed): "
                   "this report shows what was recorded up to the last completed trial.</p>")
    elif a.get("status") == "aborted":
        out.append("<p class='warn'>The session was aborted before its last trial.</p>")
    for p in d.problems:
        out.append(f"<p class='warn'>Problem reading the file: {_e(p)}</p>")
    tr = d.tables.get("trials")
    if tr and len(tr["trial"]):
        ok = tr["interrupted"] == 0
        out.append(f"<p>{int(ok.sum())} completed trials in {len(np.unique(tr['block'][ok]))} blocks "
                   f"({int((~ok).sum())} interrupted attempts), {tr['captured'][ok].mean():.0%} captured, "
                   f"median duration {np.median(tr['duration'][ok]):.2f} s.</p>")
    return "\n".join(out)


def _config_section(d: SessionData) -> str:
    import tomllib

    text = str(d.attrs.get("config_toml", ""))
    try:
        config = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        config = {}
    out = ["<h2>Protocol and configuration</h2><div style='display:flex; gap:2em; flex-wrap:wrap; "
           "align-items:flex-start'>"]
    for section in ("protocol", "glove", "estimator"):
        values = config.get(section, {})
        rows = [(k, v) for k, v in values.items() if not isinstance(v, dict)]
        if rows:
            out.append(f"<div><b>[{section}]</b>" + _table(None, rows) + "</div>")
    out.append("</div>")
    settings = config.get("curriculum", {}).get("settings", {})
    out.append("<p>Curriculum settings: " + (", ".join(f"{_e(k)} = {_e(v)}" for k, v in settings.items())
                                             or "the plugin's defaults") + ".</p>")
    out.append("<details><summary>The whole resolved configuration (TOML)</summary>"
               f"<pre>{_e(text) or 'missing'}</pre></details>")
    return "\n".join(out)


def _calibration_section(d: SessionData, out_dir: Path, hold_tol: float | None) -> str:
    fx = d.fixed
    C = fx.get("calibration/C")
    if C is None or not np.all(np.isfinite(C)):
        return "<h2>Calibration</h2><p class='warn'>No calibration in this file (the session ended before it finished).</p>"
    q_mean = fx["calibration/q_mean"]
    cal = d.tables.get("calibration", {})
    q, labels = cal.get("q"), cal.get("labels")
    rows, points = [], []
    if q is not None and len(q):
        labels = np.asarray(labels).astype(str)
        for name in dict.fromkeys(labels):
            g = q[labels == name]
            rms = hold_rms(g)
            x = C @ (g.mean(axis=0) - q_mean) + WINDOW / 2
            points.append((name, x, (g - q_mean) @ C.T + WINDOW / 2))
            verdict = "" if hold_tol is None else ("steady" if rms <= hold_tol else "NOT HELD")
            rows.append((name, len(g), round(rms, 4), verdict, round(float(x[0]), 2), round(float(x[1]), 2)))
    ev = np.asarray(fx["calibration/eigenvalues"], dtype=float)
    frac = ev / ev.sum()
    fig = _figure(10, 4.2)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(1.1, 1))
    ax1.add_patch(_rect(0, 0, WINDOW, WINDOW, "#888888"))
    for k, (tx, ty) in enumerate(TARGETS):
        ax1.add_patch(_rect(tx - HALF_SQUARE, ty - HALF_SQUARE, 2 * HALF_SQUARE, 2 * HALF_SQUARE,
                            TARGET_COLORS[k]))
    lo, hi = -0.5, WINDOW + 0.5
    for name, x, xs in points:
        ax1.plot(xs[:, 0], xs[:, 1], ".", ms=2, alpha=0.4)
        ax1.annotate(name, x, xytext=(4, 4), textcoords="offset points", fontsize=8, weight="bold")
        lo, hi = min(lo, xs.min() - 0.3), max(hi, xs.max() + 0.6)
    ax1.set(aspect="equal", xlim=(lo, hi), ylim=(lo, hi), xlabel="x (game units)",
            ylabel="y (game units)", title="calibration postures through the mapping")
    n = len(frac)
    ax2.bar(np.arange(1, n + 1), frac, color=["#1f77b4"] * min(4, n) + ["#bbbbbb"] * max(0, n - 4))
    ax2.set(xlabel="principal component", ylabel="fraction of variance",
            title=f"4 synergies explain {float(fx['calibration/explained']):.1%}")
    fig.savefig(out_dir / "calibration.png")
    head = ("posture", "samples", "hold RMS (rad)", f"vs {hold_tol} rad" if hold_tol else "", "cursor x", "cursor y")
    table = _table(head, rows, ["fault" if r[3] == "NOT HELD" else "" for r in rows]) if rows else \
        "<p class='warn'>The posture samples are missing.</p>"
    return ("<h2>Calibration</h2>"
            f"<p>{len(q) if q is not None else 0} samples of {len(rows)} postures; the 4 synergies explain "
            f"{float(fx['calibration/explained']):.1%} of the variance; one game unit is "
            f"{float(fx['calibration/unit']):.4g} raw PCA-projection units. A posture held still has a "
            "small hold RMS; the postures should spread over the window so that every target is "
            "reachable.</p>" + table + "<img src='calibration.png' alt='calibration'>")


def _rect(x, y, w, h, color):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, fill=False, edgecolor=color, lw=1.2)


def _skill_section(d: SessionData, out_dir: Path) -> str:
    est, truth, tr = d.tables.get("estimates"), d.tables.get("truth"), d.tables.get("trials")
    if not (est and len(est["trial"])) and not (truth and len(truth["fme"])):
        return "<h2>Skill (FME)</h2><p class='warn'>No skill estimates in this file (the estimator was off or no trial finished).</p>"
    fig = _figure()
    ax = fig.subplots()
    text = []
    if est and len(est["trial"]):
        k = est["trial"] + 1
        ax.fill_between(k, est["fme_lo"], est["fme_hi"], color="#1f77b4", alpha=0.25, lw=0,
                        label="90 % band")
        ax.plot(k, est["fme_mean"], color="#1f77b4", label="particle-filter estimate")
        text.append(f"After trial {int(k[-1])} the estimated FME is {est['fme_mean'][-1]:.3f} (90 % band "
                    f"{est['fme_lo'][-1]:.3f} to {est['fme_hi'][-1]:.3f}), from {est['fme_mean'][0]:.3f} "
                    "after the first trial.")
        low = est["ess"] < 0.1 * np.nanmax(est["ess"])
        if low.any():
            text.append(f"The particle cloud's effective sample size fell below a tenth of its peak after "
                        f"{int(low.sum())} trials.")
    if truth and len(truth["fme"]):
        ax.plot(np.arange(1, len(truth["fme"]) + 1), truth["fme"], "--", color="#ff7f0e",
                label="true FME (simulated participant)")
        text.append(f"The simulated participant's true FME after the last trial: {truth['fme'][-1]:.3f}.")
    if tr and len(tr["trial"]):
        _block_lines(ax, tr)
    ax.set(xlabel="trial", ylabel="FME", ylim=(0, None), title="feature-mapping error per trial")
    ax.legend(loc="upper right")
    fig.savefig(out_dir / "skill.png")
    return ("<h2>Skill (FME)</h2><p>FME = ||C - W_hat Phi|| / ||C|| measures how far the learner's "
            "internal model is from the mapping (1: no knowledge, 0: learned). " + " ".join(text)
            + "</p><img src='skill.png' alt='FME estimate'>")


def _performance_section(d: SessionData, out_dir: Path) -> str:
    tr = d.tables.get("trials")
    if not (tr and len(tr["trial"])):
        return "<h2>Performance</h2><p class='warn'>No trials in this file.</p>"
    ok = tr["interrupted"] == 0
    k = tr["trial"][ok] + 1
    fig = _figure(9, 5.2)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    colors = [TARGET_COLORS[target_index(t)] for t in tr["target"][ok]]
    for ax, key, label in ((ax1, "re", "RE (game units)"), (ax2, "sot", "SoT")):
        v = tr[key][ok]
        ax.scatter(k, v, s=6, c=colors)
        w = min(20, len(v))
        ax.plot(k[w - 1:], np.convolve(v, np.ones(w) / w, mode="valid"), color="k", lw=1.2,
                label=f"mean of {w} trials")
        _block_lines(ax, {"block": tr["block"][ok], "trial": tr["trial"][ok]})
        ax.set(ylabel=label)
        ax.legend(loc="upper right")
    ax1.set_title("reach error and straightness per trial (colour: target)")
    ax2.set_xlabel("trial")
    fig.savefig(out_dir / "performance.png")
    rows = []
    for b in np.unique(tr["block"][ok]):
        m = ok & (tr["block"] == b)
        rows.append((int(b) + 1, int(m.sum()), f"{tr['captured'][m].mean():.0%}", round(float(np.median(tr["duration"][m])), 2),
                     round(float(np.median(tr["re"][m])), 3), round(float(np.median(tr["sot"][m])), 3),
                     round(float(np.mean(tr["score"][m])), 1)))
    return ("<h2>Performance</h2><p>RE: distance from cursor to target at the end of the movement or 2 s "
            "after its start; SoT: the largest distance of the path from the straight start-to-target "
            "line, over that line's length (docs/game.md).</p>"
            + _table(("block", "trials", "captured", "median duration (s)", "median RE", "median SoT",
                      "mean score"), rows)
            + "<img src='performance.png' alt='RE and SoT per trial'>")


def _decision_section(d: SessionData, out_dir: Path) -> str:
    dec = d.tables.get("decisions")
    if not (dec and len(dec["trial"])):
        return "<h2>Decisions</h2><p class='warn'>No curriculum decisions in this file.</p>"
    fallback = dec["fallback"].astype(bool)
    fig = _figure(9, 4.6)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    k = dec["trial"] + 1
    ax1.scatter(k, dec["chosen"] + 1, s=8, c=[TARGET_COLORS[c] for c in dec["chosen"]])
    if fallback.any():
        ax1.scatter(k[fallback], dec["chosen"][fallback] + 1, s=40, facecolors="none", edgecolors="r",
                    label="fallback (random)")
        ax1.legend(loc="upper right")
    ax1.set(ylabel="target chosen", yticks=[1, 2, 3, 4], title="the curriculum's choices")
    ax2.plot(k, dec["planning_ms"], ".", ms=3, label="planning")
    ax2.plot(k, dec["waited_ms"], ".", ms=3, label="game waited")
    ax2.set(xlabel="trial", ylabel="ms")
    ax2.legend(loc="upper right")
    fig.savefig(out_dir / "decisions.png")
    counts = np.bincount(dec["chosen"], minlength=len(TARGETS))
    rows = [(f"{i + 1} ({x:g}, {y:g})", int(counts[i]), f"{counts[i] / len(dec['chosen']):.0%}")
            for i, (x, y) in enumerate(TARGETS)]
    plan = dec["planning_ms"][np.isfinite(dec["planning_ms"])]
    times = (f"planning took a median {np.median(plan):.1f} ms (95th percentile {np.percentile(plan, 95):.1f} ms)"
             if len(plan) else "no planning times")
    return ("<h2>Decisions</h2>"
            f"<p>{len(dec['trial'])} decisions; {int(fallback.sum())} fallbacks to a random target "
            f"(the plugin failed or was late); {times}; the game waited at most "
            f"{np.nanmax(dec['waited_ms']):.1f} ms for a decision.</p>"
            + _table(("target", "chosen", "share"), rows) + "<img src='decisions.png' alt='decisions'>")


def _events_section(d: SessionData, t0: float) -> str:
    ev = d.tables.get("events")
    if not (ev and len(ev["t"])):
        return "<h2>Events</h2><p>No events: no pause, break, glove fault, warning or error was recorded.</p>"
    kinds = np.asarray(ev["kind"]).astype(str)
    names, counts = np.unique(kinds, return_counts=True)
    rows = [(round(float(t - t0), 2), k, m) for t, k, m in zip(ev["t"], kinds, ev["message"])]
    faults = int(np.isin(kinds, FAULTS).sum())
    return ("<h2>Events</h2><p>" + ", ".join(f"{c} {_e(n)}" for n, c in zip(names, counts))
            + f"; {faults} of them glove faults, warnings or errors (highlighted).</p>"
            + _table(("time (s)", "kind", "message"), rows, ["fault" if k in FAULTS else "" for k in kinds]))


def _trials_section(d: SessionData) -> str:
    tr = d.tables.get("trials")
    if not (tr and len(tr["trial"])):
        return ""
    rows = [(int(tr["trial"][i]) + 1, int(tr["block"][i]) + 1, target_index(tr["start"][i]) + 1,
             target_index(tr["target"][i]) + 1, round(float(tr["duration"][i]), 2),
             "yes" if tr["captured"][i] else "no", round(float(tr["re"][i]), 3), round(float(tr["sot"][i]), 3),
             int(tr["score"][i]), "yes" if tr["interrupted"][i] else "")
            for i in range(len(tr["trial"]))]
    return ("<h2>Every trial</h2><details><summary>the table of all trials</summary>"
            + _table(("trial", "block", "from", "to", "duration (s)", "captured", "RE", "SoT", "score",
                      "interrupted"), rows, ["fault" if r[-1] else "" for r in rows])
            + "</details>")


def write_report(path: str | Path, out_dir: str | Path) -> Path:
    """Write ``out_dir/report.html`` and its PNGs for the session file ``path``; returns the page."""
    import tomllib

    d = read_session(path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportError(f"--out {out_dir} is a file; give a folder for the report")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"cannot create the report folder {out_dir}: {exc}") from None
    try:
        hold_tol = tomllib.loads(str(d.attrs.get("config_toml", ""))).get("calibration", {}).get("hold_tol_rad")
    except tomllib.TOMLDecodeError:
        hold_tol = None
    times = [v for v in (d.tables.get("stream", {}).get("t"), d.tables.get("events", {}).get("t"))
             if v is not None and len(v)]
    t0 = float(min(np.min(v) for v in times)) if times else 0.0
    a = d.attrs
    title = f"Session report: {a.get('participant', '?')}, {a.get('curriculum', '?')} curriculum"
    body = [f"<h1>{_e(title)}</h1>",
            f"<p class='muted'>{_e(Path(path).name)}, written by curriculum-console report.</p>",
            _session_section(d), _config_section(d), _calibration_section(d, out_dir, hold_tol),
            _skill_section(d, out_dir), _performance_section(d, out_dir), _decision_section(d, out_dir),
            _events_section(d, t0), _trials_section(d)]
    page = out_dir / REPORT
    page.write_text("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
                    f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>\n"
                    + "\n".join(body) + "\n</body></html>\n", encoding="utf-8")
    return page

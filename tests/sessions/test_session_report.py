"""The session report: its page and figures, checked against the session file."""
from __future__ import annotations

from html.parser import HTMLParser

import numpy as np
import pytest

from console.cli import main
from sessions import config as cfg
from sessions.estimation import make_estimator
from sessions.session_file import SessionWriter, read_session
from sessions.simulate import build_simulated

PNG = b"\x89PNG\r\n\x1a\n"


class Page(HTMLParser):
    """The images and the table rows (as lists of cell texts) of an HTML page."""

    def __init__(self, text):
        super().__init__()
        self.images, self.rows, self._row, self._cell = [], [], None, None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.rows.append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    """2 blocks x 4 trials, heuristic curriculum, estimates: a break event between the blocks."""
    path = tmp_path_factory.mktemp("report") / "P009.h5"
    config = cfg.resolve({"session.participant": "P009", "session.curriculum": "heuristic",
                          "protocol.blocks": 2, "protocol.trials_per_block": 4,
                          "protocol.familiarization_s": 0.5, "calibration.hold_s": 0.6})
    build_simulated(config, path, estimator=make_estimator(config)).runner.run()
    return path


def test_report_page_and_figures_match_the_file(session_file, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(session_file), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out / 'report.html'}"
    text = (out / "report.html").read_text()
    page = Page(text)
    assert sorted(page.images) == ["calibration.png", "decisions.png", "performance.png", "skill.png"]
    for name in page.images:
        assert (out / name).read_bytes()[:8] == PNG and (out / name).stat().st_size > 10_000
    d = read_session(session_file)
    tr, est = d.tables["trials"], d.tables["estimates"]
    assert "P009, heuristic curriculum" in text and "8 completed trials in 2 blocks" in text
    assert (f"the estimated FME is {est['fme_mean'][-1]:.3f} (90 % band {est['fme_lo'][-1]:.3f} to "
            f"{est['fme_hi'][-1]:.3f})") in text
    by_block = {r[0]: r for r in page.rows if len(r) == 7 and r[0] in ("1", "2")}
    for b in (0, 1):
        m = tr["block"] == b
        assert by_block[str(b + 1)][4] == str(round(float(np.median(tr["re"][m])), 3))
        assert by_block[str(b + 1)][5] == str(round(float(np.median(tr["sot"][m])), 3))
    trial_rows = [r for r in page.rows if len(r) == 10 and r[0].isdigit()]
    assert [float(r[6]) for r in trial_rows] == [round(float(v), 3) for v in tr["re"]]
    cal, C, q_mean = d.tables["calibration"], d.fixed["calibration/C"], d.fixed["calibration/q_mean"]
    labels = cal["labels"].astype(str)
    g = cal["q"][labels == labels[0]]
    rms = np.sqrt(np.mean((g - np.median(g, axis=0)) ** 2))
    row = next(r for r in page.rows if r[0] == labels[0] and len(r) == 6)
    assert float(row[2]) == pytest.approx(rms, abs=1e-4) and row[3] == "steady"
    assert float(row[4]) == pytest.approx(C[0] @ (g.mean(axis=0) - q_mean) + 2.5, abs=0.01)
    assert ["break", "break before block 2"] == next(r[1:] for r in page.rows if r[1:2] == ["break"])
    assert d.attrs["config_toml"].splitlines()[0] in text  # the whole configuration is in the page


def test_a_file_cut_off_at_its_start_says_what_is_missing(tmp_path):
    path = tmp_path / "cut.h5"
    writer = SessionWriter(path, {"participant": "P010", "curriculum": "random", "config_toml": ""}, 20)
    writer.f.close()  # as if the process died right after creating the file
    assert main(["report", str(path), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.html").read_text()
    assert "The session did not finish" in text and "No calibration in this file" in text
    assert "No trials in this file" in text and Page(text).images == []


def test_mistakes_give_one_line(session_file, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert main(["report", str(session_file), "--out", str(tmp_path / "afile")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("curriculum-console: error: --out") and err.count("\n") == 1
    assert main(["report", str(tmp_path / "none.h5"), "--out", str(tmp_path / "r")]) == 2
    assert "does not exist" in capsys.readouterr().err

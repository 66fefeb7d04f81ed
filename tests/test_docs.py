"""Every command block of the README and docs/ runs as written, from the repository root, and
leaves ``git status`` as it was.

A command block is a fenced block marked ``bash`` (or ``sh``, ``shell``). Each runs in one
``bash -e`` shell from the repository root, with this interpreter's environment (every extra is
installed by the test extra), so two things are taken out of a block: the ``python3 -m venv
.venv && . .venv/bin/activate && pip install ... &&`` prefix of the README's commands and
``pip install`` lines. An HTML comment on the line before the fence says what else the test
does with the block:

- ``<!-- docs-test: skip: REASON -->``: not run (it installs system packages, needs hardware
  or a remote cluster, or is the test suite itself); the reason is reported.
- ``<!-- docs-test: quick: "OLD" => "NEW"; ... -->``: where a command takes minutes, these
  replacements make it short; ``CC_DOCS_FULL=1`` runs the block as written.
- ``<!-- docs-test: until-stopped -->``: every line is a server that runs until Ctrl-C; each
  must print its first line on stdout (it serves from then on) and still be running then, when
  the test stops it with SIGINT; it must then exit with status 0.
"""
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import git_status

ROOT = Path(__file__).resolve().parents[1]
FULL = os.environ.get("CC_DOCS_FULL") == "1"
FENCE = re.compile(r"(?:<!-- docs-test: (?P<note>.*?) -->\n)?```(?:bash|sh|shell)\n(?P<body>.*?)```", re.S)
VENV_PREFIX = re.compile(r"^python3 -m venv \.venv && \. \.venv/bin/activate && pip install [^&]+&& ")


def doc_files():
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "resources" / "models" / "README.md"]


def blocks():
    out = []
    for path in doc_files():
        text = path.read_text("utf-8")
        for m in FENCE.finditer(text):
            line = text.count("\n", 0, m.start("body"))
            out.append(pytest.param(m.group("note") or "", m.group("body"),
                                    id=f"{path.relative_to(ROOT)}:{line}"))
    return out


def script_of(body: str, note: str) -> str:
    """The block as the test runs it: continuation lines joined, the install steps taken out,
    the quick replacements applied (unless CC_DOCS_FULL=1)."""
    lines = []
    for line in body.replace("\\\n", " ").splitlines():
        line = VENV_PREFIX.sub("", line.strip())
        if line and not line.startswith("pip install"):
            lines.append(line)
    script = "\n".join(lines)
    if note.startswith("quick:") and not FULL:
        for pair in note[len("quick:"):].split(";"):
            old, new = (s.strip().strip('"') for s in pair.split("=>"))
            assert old in script, f"quick replacement {old!r} not in the block"
            script = script.replace(old, new)
    return script


def environment(tmp: Path) -> dict:
    """This interpreter's environment first on PATH; ``DOCS_TMP`` a scratch folder for the quick
    replacements' outputs."""
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", DOCS_TMP=str(tmp))
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


@pytest.mark.slow
def first_line(proc, timeout_s: float) -> str:
    """The first line the process prints on stdout, or "" when it ends or stays silent for
    ``timeout_s`` seconds (never blocks longer)."""
    import selectors

    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout_s):
            return ""
    return proc.stdout.readline()


@pytest.mark.parametrize("note, body", blocks())
def test_the_command_block_runs_and_leaves_the_repository_clean(note, body, tmp_path):
    if note.startswith("skip:"):
        pytest.skip(note[len("skip:"):].strip())
    if not (ROOT.parent / "shared" / "data").exists() and "../shared/data" in body:
        pytest.skip("../shared/data (the public participant) is not beside the checkout")
    before = git_status()
    script = script_of(body, note)
    if note == "until-stopped":
        for line in script.splitlines():
            proc = subprocess.Popen(["bash", "-c", f"exec {line}"], cwd=ROOT, env=environment(tmp_path),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            ready = first_line(proc, timeout_s=120)  # e.g. the device path: it serves now
            alive = proc.poll() is None
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=30)
            assert ready and alive, f"{line!r} ended by itself: {err[-2000:]}"
            assert "Traceback" not in err, err[-2000:]
            assert proc.returncode == 0, err[-2000:]
    else:
        res = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=ROOT, env=environment(tmp_path),
                             capture_output=True, text=True, timeout=1800)
        assert res.returncode == 0, f"{script}\n--- stdout\n{res.stdout[-3000:]}\n--- stderr\n{res.stderr[-3000:]}"
    assert git_status() == before, "the commands changed the repository (git status)"


def test_every_annotation_is_known_and_every_doc_has_its_blocks_found():
    for param in blocks():
        note = param.values[0]
        assert note == "" or note == "until-stopped" or note.startswith(("skip:", "quick:")), param.id
    assert any(p.id.startswith("README.md") for p in blocks())

"""The command line as a user runs it: results, and one clear line for every mistake."""
import subprocess
import sys

import pytest

from sessions.session_file import read_session


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def assert_one_line_error(res, *words):
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("curriculum-console: error:")
    assert "Traceback" not in res.stderr
    for w in words:
        assert w in lines[0]


def test_simulate_then_inspect(tmp_path):
    out = tmp_path / "run.h5"
    res = cli("simulate", "--trials", "12", "--blocks", "2", "--seed", "2", "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    assert "completed: 12 trials" in res.stdout
    d = read_session(out)
    assert d.rows("trials") == 12 and d.attrs["seed"] == 2 and d.attrs["curriculum"] == "random"
    assert "[protocol]" in d.attrs["config_toml"] and "trials_per_block = 6" in d.attrs["config_toml"]
    res = cli("inspect", str(out))
    assert res.returncode == 0
    assert "status completed" in res.stdout and "trials: 12 completed in blocks 1-2" in res.stdout


def test_inspect_a_damaged_file_says_what_is_missing(tmp_path):
    out = tmp_path / "run.h5"
    assert cli("simulate", "--trials", "6", "--blocks", "1", "--out", str(out), "--quiet").returncode == 0
    data = bytearray(out.read_bytes())
    # bytes overwritten inside the stream's chunks: the checksums catch them, the rest is summarised
    d = read_session(out)
    start = len(data) // 2
    data[start:start + 20000] = bytes(20000)
    bad = tmp_path / "bad.h5"
    bad.write_bytes(bytes(data))
    res = cli("inspect", str(bad))
    assert res.returncode == 0, res.stderr
    assert "problem:" in res.stdout and "are lost (a chunk fails its checksum)" in res.stdout
    assert "participant P001" in res.stdout
    assert d.rows("trials") == 6
    # a file cut off (copy interrupted): one clear line, no traceback
    cut = tmp_path / "cut.h5"
    cut.write_bytes(bytes(data[: len(data) // 3]))
    assert_one_line_error(cli("inspect", str(cut)), "cut.h5", "truncated")


@pytest.mark.parametrize("args, words", [
    (["simulate", "--curriculum", "nonsense", "--out", "{tmp}/a.h5"], ["unknown curriculum 'nonsense'", "random"]),
    (["simulate", "--model", "nobody", "--out", "{tmp}/a.h5"], ["unknown model preset 'nobody'", "default"]),
    (["simulate", "--trials", "7", "--blocks", "2", "--out", "{tmp}/a.h5"], ["does not split"]),
    (["simulate", "--config", "{tmp}/missing.toml", "--out", "{tmp}/a.h5"], ["does not exist"]),
    (["simulate", "--config", "{tmp}/bad.toml", "--out", "{tmp}/a.h5"], ["'protocol.blocks'"]),
    (["simulate", "--out", "{tmp}/no/such/dir/a.h5"], ["does not exist"]),
    (["inspect", "{tmp}/missing.h5"], ["does not exist"]),
    (["inspect", "{tmp}/bad.toml"], ["not a readable HDF5"]),
])
def test_user_mistakes_print_one_line_and_exit_non_zero(tmp_path, args, words):
    (tmp_path / "bad.toml").write_text("[protocol]\nblocks = 'eight'\n")
    res = cli(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert_one_line_error(res, *words)
    assert not (tmp_path / "a.h5").exists()  # a mistake leaves no half-written file


def test_existing_output_is_not_overwritten_without_force(tmp_path):
    out = tmp_path / "keep.h5"
    out.write_bytes(b"precious")
    assert_one_line_error(cli("simulate", "--out", str(out)), "--force")
    assert out.read_bytes() == b"precious"


def test_zero_blocks_is_refused_with_or_without_trials(tmp_path):
    for extra in (["--blocks", "0"], ["--blocks", "0", "--trials", "60"]):
        res = cli("simulate", *extra, "--out", str(tmp_path / "a.h5"), "--quiet")
        assert res.returncode == 2 and "'protocol.blocks' must be an integer in [1, 100], got 0" in res.stderr
        assert not (tmp_path / "a.h5").exists()


def test_inspect_says_a_session_without_the_filter_has_no_estimates_by_choice(tmp_path):
    config = tmp_path / "nofilter.toml"
    config.write_text("[estimator]\nenabled = false\n")
    out = tmp_path / "nf.h5"
    assert cli("simulate", "--trials", "3", "--blocks", "1", "--config", str(config), "--out", str(out),
               "--quiet").returncode == 0
    res = cli("inspect", str(out))
    assert res.returncode == 0, res.stderr
    assert "estimates: none (recorded with [estimator] enabled = false)" in res.stdout
    assert "estimates: missing" not in res.stdout

"""Session setup: who, which curriculum, which glove, which model, where the file goes.

:class:`SetupForm` collects a :class:`sessions.config.SessionConfig` (the optional config file
overlaid with what the form says) and the output path, refusing with a message on the form
what would go wrong: a pseudonym that looks like a real name, an output file that exists (a
session file is never overwritten), a missing folder, a bad config file or curriculum
settings. Nothing typed is lost by a refusal. The form also looks for interrupted sessions
(status "running") in the output folder, in a worker thread, and lists them.
"""
from __future__ import annotations

import datetime as _dt
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w
from PySide6.QtCore import QRegularExpression, Qt, Signal
from PySide6.QtGui import QRegularExpressionValidator
from PySide6.QtWidgets import (QCheckBox, QComboBox, QFileDialog, QFormLayout, QGroupBox,
                               QHBoxLayout, QLabel, QLineEdit, QPlainTextEdit, QProgressBar,
                               QPushButton, QSpinBox, QVBoxLayout, QWidget)

from console.gui.glove_rows import GloveRow
from console.gui.workers import run_in_worker
from core.errors import ConfigError, ConsoleError, NotASessionFile, SessionFileError
from plugins import registry
from sessions import config as cfg
from sessions import gloves
from sessions.config import pseudonym_problem
from sessions.resources import load_preset, preset_names
from sessions.session_file import read_session

#: The form holds exactly the ranges the configuration allows (sessions.config.BOUNDS).
SEED_MAX = cfg.BOUNDS["session.seed"][2]
BLOCKS_MAX = cfg.BOUNDS["protocol.blocks"][2]
TRIALS_MAX = cfg.BOUNDS["protocol.trials_per_block"][2]
#: The keys the form shows (dotted; open tables whole). Loading a config file fills the form's
#: fields for the keys the file sets and leaves the others as typed.
#: (Every registered glove source's ``glove.<name>`` table too: :attr:`SetupForm.form_keys`.)
FORM_KEYS = ("session.participant", "session.curriculum", "curriculum.settings", "session.model",
             "session.seed", "protocol.blocks", "protocol.trials_per_block", "glove.source",
             "glove.realtime", "lsl.enabled")


def check_pseudonym(text: str) -> str | None:
    """Why ``text`` is not acceptable as a participant pseudonym, or None (the rule of
    :func:`sessions.config.pseudonym_problem`, which the command line applies too)."""
    return pseudonym_problem(text)


def check_output(text: str) -> str | None:
    """Why ``text`` cannot be the new session file, or None."""
    if not text.strip():
        return "Choose the output file for the session."
    path = Path(text.strip()).expanduser()
    if path.suffix != ".h5":
        return f"The session file must end in .h5 ({path.name} does not)."
    if not path.parent.is_dir():
        return f"Folder {path.parent} does not exist; create it or choose another output file."
    if path.exists():
        return (f"{path} already exists and a session file is never overwritten; choose another "
                "file name.")
    return None


@dataclass
class FolderScan:
    """What :func:`find_interrupted` found in a folder. ``interrupted``: files that can be
    resumed, as (path, participant, status, completed trials); ``resumed``: interrupted files
    another file of the folder already continues (its ``resumed_from``) -> that file;
    ``damaged``: (path, why) of files that could not be read, or only in part."""

    interrupted: list = field(default_factory=list)
    resumed: dict = field(default_factory=dict)
    damaged: list = field(default_factory=list)


def find_interrupted(folder: Path) -> FolderScan:
    """Session files in ``folder`` that did not complete: status still "running" (the process
    died) or "aborted", unless another file there already resumed them. A file that cannot be
    read, or only in part, is named in ``damaged`` and the scan goes on with the others."""
    scan, candidates = FolderScan(), []
    for path in sorted(folder.glob("*.h5")):
        if ".before-recover" in path.name:  # the backup `recover` keeps, not a session to resume
            continue
        try:
            data = read_session(path)
        except NotASessionFile:
            continue  # another program's HDF5 file: not ours to list
        except SessionFileError as exc:
            scan.damaged.append((path, str(exc)))
            continue
        except Exception as exc:  # noqa: BLE001 - one bad file must not hide the others
            scan.damaged.append((path, f"{type(exc).__name__}: {exc}"))
            continue
        if data.problems:
            scan.damaged.append((path, "; ".join(data.problems)))
        origin = data.attrs.get("resumed_from")
        if origin:
            scan.resumed[Path(str(origin)).resolve()] = path
        status = data.attrs.get("status")
        if status in ("running", "aborted", "interrupted"):
            interrupted = data.tables.get("trials", {}).get("interrupted")
            damaged_trials = any(p.startswith("trials/") for p in data.problems)  # lost rows
            done = (int((np.asarray(interrupted) == 0).sum())
                    if interrupted is not None and not damaged_trials else None)
            candidates.append((path, str(data.attrs.get("participant", "?")), status, done))
    scan.resumed = {old: new for old, new in scan.resumed.items() if old.parent == folder.resolve()}
    scan.interrupted = [c for c in candidates if c[0].resolve() not in scan.resumed]
    return scan


class SeedEdit(QLineEdit):
    """A seed from 0 to :data:`SEED_MAX` (digits only; a spin box stops at 2^31 - 1)."""

    def __init__(self, parent=None):
        super().__init__("0", parent)
        self.setValidator(QRegularExpressionValidator(QRegularExpression(r"[0-9]{1,19}"), self))

    def value(self) -> int:
        """The seed; ConfigError when the field is empty or above :data:`SEED_MAX`."""
        text = self.text().strip()
        if not text:
            raise ConfigError("Enter a seed (a whole number from 0).")
        value = int(text)
        if value > SEED_MAX:
            raise ConfigError(f"The seed must be at most {SEED_MAX}, got {value}.")
        return value

    def setValue(self, value: int) -> None:  # noqa: N802 - the spin box's name
        self.setText(str(int(value)))


class SetupForm(QWidget):
    """The setup page. ``start_requested(config, path)`` when the experimenter clicks Start
    and everything checks out; ``resume_requested(old, new)`` to continue an interrupted
    session into the output file; ``review_requested(path)`` to open a file in the review."""

    start_requested = Signal(object, object)
    resume_requested = Signal(object, object)
    review_requested = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        self._out_auto = True
        form = QFormLayout()
        self.pseudonym = QLineEdit("P001")
        self.pseudonym.setToolTip("A code, never the participant's name")
        form.addRow("Participant pseudonym", self.pseudonym)

        self.curriculum = QComboBox()
        self.curriculum.addItems(sorted(registry.available()))
        form.addRow("Curriculum", self.curriculum)
        self.settings = QPlainTextEdit()
        self.settings.setPlaceholderText("curriculum settings as TOML, e.g.  horizon = 4")
        self.settings.setFixedHeight(60)
        self.settings.setTabChangesFocus(True)  # Tab moves on (TOML needs no tabs)
        form.addRow("Curriculum settings", self.settings)

        # one generated row per registered glove source (sessions.gloves; console.gui.glove_rows)
        self.glove = QComboBox()
        self.glove_rows: dict[str, GloveRow] = {}
        broken = []
        defaults = cfg.resolve()  # the form starts from them (_fill_from below)
        default = defaults["glove.source"]  # offered first, the others as registered
        for name in sorted(gloves.available(), key=lambda n: n != default):
            try:
                cls = gloves.load(name)
            except ConsoleError as exc:  # a broken glove plugin is named, the others offered
                broken.append(str(exc))
                continue
            self.glove.addItem(cls.label, name)
            self.glove_rows[name] = GloveRow(name, cls)
        self.realtime = QCheckBox("real time: 100 Hz of wall time (off: as fast as the CPU allows)")
        self.realtime.setChecked(True)
        glove_row = QVBoxLayout()
        glove_row.addWidget(self.glove)
        for row in self.glove_rows.values():
            glove_row.addWidget(row)
        glove_row.addWidget(self.realtime)
        form.addRow("Glove", glove_row)
        # the built-in sources' fields by name, as the rest of the console knows them
        self.dk1_row, self.replay_row = self.glove_rows["dk1"], self.glove_rows["replay"]
        self.port = self.dk1_row.widget("port")
        self.replay_path = self.replay_row.widget("path")

        self.model = QComboBox()
        self.model.addItems(preset_names())
        self.model.setToolTip("Model preset of the simulated participant and of the estimator")
        form.addRow("Model preset", self.model)
        self.seed = SeedEdit()
        form.addRow("Seed", self.seed)
        self.blocks = QSpinBox()
        self.blocks.setRange(1, BLOCKS_MAX)
        self.trials = QSpinBox()
        self.trials.setRange(1, TRIALS_MAX)
        protocol = QHBoxLayout()
        protocol.addWidget(self.blocks)
        protocol.addWidget(QLabel("blocks of"))
        protocol.addWidget(self.trials)
        protocol.addWidget(QLabel("trials"))
        protocol.addStretch(1)
        form.addRow("Training", protocol)

        self.output = QLineEdit()
        browse_out = QPushButton("Browse...")
        browse_out.clicked.connect(self._browse_output)
        out_row = QHBoxLayout()
        out_row.addWidget(self.output, 1)
        out_row.addWidget(browse_out)
        form.addRow("Output file", out_row)
        self.lsl = QCheckBox("publish glove, cursor and game events (this machine only unless the "
                             "config sets [lsl] scope = \"network\")")
        self.lsl.setToolTip("Lab Streaming Layer outlets for LabRecorder and other lab instruments "
                            "(needs the lsl extra)")
        form.addRow("Lab Streaming Layer", self.lsl)

        self.config_path = QLineEdit()
        self.config_path.setPlaceholderText("optional session TOML (defaults otherwise)")
        browse_cfg = QPushButton("Browse...")
        browse_cfg.clicked.connect(self._browse_config)
        self.load_config = QPushButton("Load")
        self.load_config.clicked.connect(self.apply_config_file)
        self.config_path.returnPressed.connect(self.apply_config_file)
        cfg_row = QHBoxLayout()
        cfg_row.addWidget(self.config_path, 1)
        cfg_row.addWidget(browse_cfg)
        cfg_row.addWidget(self.load_config)
        form.addRow("Config file", cfg_row)

        self.message = QLabel()
        self.message.setWordWrap(True)
        self.message.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.interrupted_box = QGroupBox("Interrupted sessions in the output folder")
        self.interrupted_label = QLabel()
        self.interrupted_label.setWordWrap(True)
        self.interrupted_choice = QComboBox()
        self.resume_button = QPushButton("Resume into the output file")
        self.resume_button.clicked.connect(self.request_resume)
        self.recover_button = QPushButton("Recover")
        self.recover_button.setToolTip(
            "Make a crashed session's file open in any HDF5 reader (MATLAB, HDFView, h5dump): "
            "clears its write flags, checks its checksums, marks it interrupted; a backup copy "
            "is kept beside it")
        self.recover_button.clicked.connect(self.request_recover)
        self.review_interrupted = QPushButton("Review")
        self.review_interrupted.clicked.connect(
            lambda: self.review_requested.emit(self.interrupted_choice.currentData()))
        box = QVBoxLayout(self.interrupted_box)
        box.addWidget(self.interrupted_label)
        row = QHBoxLayout()
        row.addWidget(self.interrupted_choice, 1)
        row.addWidget(self.resume_button)
        row.addWidget(self.recover_button)
        row.addWidget(self.review_interrupted)
        box.addLayout(row)
        self.interrupted_box.hide()

        self.warmup_label = QLabel()
        self.warmup_bar = QProgressBar()
        self.warmup_bar.setRange(0, 0)
        self.warmup_bar.setTextVisible(False)
        self.start = QPushButton("Start session")
        self.start.setDefault(True)
        self.start.clicked.connect(self.request_start)

        layout = QVBoxLayout(self)
        title = QLabel("<h2>New session</h2>")
        layout.addWidget(title)
        layout.addLayout(form)
        layout.addWidget(self.message)
        layout.addWidget(self.interrupted_box)
        layout.addStretch(1)
        warm = QHBoxLayout()
        warm.addWidget(self.warmup_label, 1)
        warm.addWidget(self.warmup_bar)
        layout.addLayout(warm)
        layout.addWidget(self.start)

        self.pseudonym.textEdited.connect(self.suggest_output)
        self.output.textEdited.connect(self._output_edited)
        self.output.editingFinished.connect(self.scan_output_folder)
        self.glove.currentIndexChanged.connect(self._glove_changed)
        self._fill_from(defaults)
        self._glove_changed()
        self.suggest_output()
        if broken:
            self.show_error("; ".join(broken))

    # -- form <-> configuration ---------------------------------------------------------------
    @property
    def form_keys(self) -> tuple[str, ...]:
        """The keys the form shows (:data:`FORM_KEYS` and each glove source's table)."""
        return (*FORM_KEYS, *(f"glove.{name}" for name in self.glove_rows))

    def _fill_from(self, config, keys=None) -> None:
        """Show a configuration's values in the form: all of them, or only those of the dotted
        ``keys`` (what a config file sets). Everything is checked first: ConfigError, with the
        form untouched, when the form cannot hold a value."""
        def given(key):
            return keys is None or any(k == key or k.startswith(key + ".") for k in keys)

        curriculum = config["session.curriculum"]
        if given("session.curriculum") and self.curriculum.findText(curriculum) < 0:
            known = ", ".join(self.curriculum.itemText(i) for i in range(self.curriculum.count()))
            raise ConfigError(f"the config names curriculum '{curriculum}', which is not installed "
                              f"(known: {known})")
        model = config["session.model"]
        if given("session.model") and model not in preset_names():
            load_preset(model)  # a preset .toml path that must exist; ConfigError names the presets
        source = config["glove.source"]
        glove = config.data.get("glove", {})
        if given("session.participant"):
            self.pseudonym.setText(config["session.participant"])
        if given("session.curriculum"):
            self.curriculum.setCurrentText(curriculum)
        if given("session.model"):
            for i in reversed(range(self.model.count())):  # a path loaded before goes
                if self.model.itemText(i) not in preset_names():
                    self.model.removeItem(i)
            if self.model.findText(model) < 0:
                self.model.addItem(model)  # a preset given as a .toml path
            self.model.setCurrentText(model)
        if given("session.seed"):
            self.seed.setValue(int(config["session.seed"]))
        if given("protocol.blocks"):
            self.blocks.setValue(int(config["protocol.blocks"]))
        if given("protocol.trials_per_block"):
            self.trials.setValue(int(config["protocol.trials_per_block"]))
        if given("glove.source"):
            self.glove.setCurrentIndex(self.glove.findData(source))
        for name, row in self.glove_rows.items():
            if given(f"glove.{name}"):
                row.set_values(glove.get(name, {}))
        if given("glove.realtime"):
            self.realtime.setChecked(bool(config["glove.realtime"]))
        if given("curriculum.settings"):
            settings = config["curriculum.settings"]
            self.settings.setPlainText(tomli_w.dumps(settings) if settings else "")
        if given("lsl.enabled"):
            self.lsl.setChecked(bool(config["lsl.enabled"]))

    def overrides(self) -> dict:
        """The form's values as dotted configuration keys (ConfigError for bad settings TOML)."""
        try:
            settings = tomllib.loads(self.settings.toPlainText())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"the curriculum settings are not valid TOML: {exc}") from None
        source = self.glove.currentData()
        glove = {"glove.source": source, "glove.realtime": self.realtime.isChecked(),
                 **{f"glove.{source}.{k}": v for k, v in self.glove_rows[source].values().items()}}
        seed = self.seed.value()
        return {
            "session.participant": self.pseudonym.text().strip(),
            "session.curriculum": self.curriculum.currentText(),
            "session.model": self.model.currentText(),
            "session.seed": seed,
            "protocol.blocks": self.blocks.value(),
            "protocol.trials_per_block": self.trials.value(),
            "curriculum.settings": settings,
            "lsl.enabled": self.lsl.isChecked(),
            **glove,
        }

    def collect(self):
        """(config, output path) for a new session; ConfigError says what to fix."""
        problem = check_pseudonym(self.pseudonym.text())
        if problem:
            raise ConfigError(problem)
        problem = check_output(self.output.text())
        if problem:
            raise ConfigError(problem)
        overrides = self.overrides()
        path = self.config_path.text().strip()
        config = cfg.load(path, overrides) if path else cfg.resolve(overrides, source="setup")
        return config, Path(self.output.text().strip()).expanduser()

    # -- actions ------------------------------------------------------------------------------
    def field_for(self, key: str):
        """The form's widget that holds the dotted configuration ``key`` (or a table it is
        in), or None when the form does not show it."""
        fields = {"session.participant": self.pseudonym, "session.curriculum": self.curriculum,
                  "curriculum.settings": self.settings, "session.model": self.model,
                  "session.seed": self.seed, "protocol.blocks": self.blocks,
                  "protocol.trials_per_block": self.trials, "glove.source": self.glove,
                  "lsl.enabled": self.lsl}
        for name, row in self.glove_rows.items():
            fields.update({f"glove.{name}.{k}": row.widget(k) for k in row.declared})
        while key and key not in fields:
            key = key.rpartition(".")[0]
        return fields.get(key)

    def show_error(self, text: str, key: str = "") -> None:
        """Show ``text`` as an error; with the dotted ``key`` it concerns (a SettingError's
        ``key``), the cursor goes into the field that holds it, if the form has one."""
        self.message.setStyleSheet("color: #b00000; font-weight: bold")
        self.message.setText(text)
        field = self.field_for(key)
        if field is not None:
            field.setFocus()

    def show_config_error(self, exc: ConfigError) -> None:
        """:meth:`show_error` of a configuration mistake, with the key it names."""
        self.show_error(str(exc), getattr(exc, "key", ""))

    def show_info(self, text: str) -> None:
        self.message.setStyleSheet("color: #205020")
        self.message.setText(text)

    def request_start(self) -> None:
        try:
            config, out = self.collect()
        except ConfigError as exc:
            self.show_config_error(exc)
            return
        self.message.clear()
        self.start_requested.emit(config, out)

    def apply_config_file(self) -> None:
        """Load the config file and show its values in the form."""
        path = self.config_path.text().strip()
        if not path:
            self.show_error("Enter the path of a session TOML file to load.")
            return
        try:
            raw = cfg.read_toml(path)
            keys = [k for k, _ in cfg.flatten(raw)]
            self._fill_from(cfg.resolve(raw, source=path), keys)
        except ConfigError as exc:
            self.show_error(f"{str(exc).rstrip('.')}. The form is as it was.", getattr(exc, "key", ""))
            return
        self.suggest_output()
        shown = [k for k in self.form_keys if any(f == k or f.startswith(k + ".") for f in keys)]
        self.show_info(
            f"Loaded {path}. The form now shows the file's {', '.join(shown) or 'no form field'}; "
            "the fields it does not set are as you typed them. Start records what the form "
            "shows, with the file's other keys (calibration, estimator, ...).")

    def set_warming_up(self, text: str | None) -> None:
        """Show the start-up progress of the numba kernels; None when they are ready."""
        busy = text is not None
        self.warmup_label.setText(text or "")
        self.warmup_bar.setVisible(busy)
        self.start.setEnabled(not busy)
        self.resume_button.setEnabled(not busy)

    def _glove_changed(self):
        kind = self.glove.currentData()
        for name, row in self.glove_rows.items():
            row.setVisible(name == kind)
        rows = self.glove_rows.get(kind)
        self.realtime.setVisible(rows is not None and "realtime" in rows.cls.session_arguments)

    def refresh_ports(self) -> None:
        """List the serial ports with a DK1's USB id again (the first choice finds it at start)."""
        self.dk1_row.refresh_devices()

    def suggest_output(self):
        if not self._out_auto:
            return
        folder = Path(self.output.text()).parent if self.output.text() else Path.cwd()
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M")
        name = self.pseudonym.text().strip() or "session"
        self.output.setText(str(folder / f"{name}-{stamp}.h5"))

    def _output_edited(self):
        self._out_auto = False

    def _browse_output(self):
        path, _ = QFileDialog.getSaveFileName(self, "Session file", self.output.text(), "Session files (*.h5)")
        if path:
            self._out_auto = False
            self.output.setText(path if path.endswith(".h5") else path + ".h5")
            self.scan_output_folder()

    def _browse_config(self):
        path, _ = QFileDialog.getOpenFileName(self, "Session configuration", "", "TOML (*.toml)")
        if path:
            self.config_path.setText(path)
            self.apply_config_file()

    # -- interrupted sessions -----------------------------------------------------------------
    def scan_output_folder(self) -> None:
        """Look for interrupted sessions in the output folder, off the GUI thread."""
        folder = Path(self.output.text().strip() or ".").expanduser().parent
        if not folder.is_dir():
            return
        run_in_worker(find_interrupted, folder, name="scan for interrupted sessions",
                      on_result=self._show_interrupted, on_error=self._scan_failed)

    def _scan_failed(self, line: str) -> None:
        self.interrupted_box.hide()
        self.show_error(f"The output folder could not be searched for interrupted sessions: {line}")

    def _show_interrupted(self, scan: FolderScan) -> None:
        self.interrupted_choice.clear()
        if not (scan.interrupted or scan.resumed or scan.damaged):
            self.interrupted_box.hide()
            return
        for path, who, status, n in scan.interrupted:
            how = {"aborted": "aborted", "interrupted": "recovered or stopped"}.get(status, "interrupted")
            after = f"after {n} trials" if n is not None else "(its trials cannot be counted)"
            self.interrupted_choice.addItem(f"{path.name}: participant {who}, {how} {after}", path)
        lines = []
        if scan.interrupted:
            lines.append(
                f"{len(scan.interrupted)} session(s) here did not finish (aborted, or the program "
                "was closed or crashed). A session can be resumed: the interrupted file is kept as "
                "it is and the session continues, with its own settings, in the output file above.")
        lines += [f"{old.name} was resumed into {new.name} (not offered again)."
                  for old, new in sorted(scan.resumed.items())]
        lines += [f"{path.name} is damaged: {why}" for path, why in scan.damaged]
        self.interrupted_label.setText("\n".join(lines))
        has_choice = bool(scan.interrupted)
        self.interrupted_choice.setVisible(has_choice)
        self.resume_button.setVisible(has_choice)
        self.recover_button.setVisible(has_choice)
        self.review_interrupted.setVisible(has_choice)
        self.interrupted_box.show()

    def request_recover(self) -> None:
        """``recover`` the chosen file (in a worker: a large file's backup takes a moment)."""
        path = self.interrupted_choice.currentData()
        if path is None:
            return
        self.recover_button.setEnabled(False)
        self.message.setText(f"Recovering {path.name}...")
        from sessions.recovery import recover

        run_in_worker(recover, path, name=f"recover {path.name}", on_result=self._show_recovered,
                      on_error=self._recover_failed)

    def _recover_failed(self, line: str) -> None:
        self.recover_button.setEnabled(True)
        self.show_error(line)

    def _show_recovered(self, lines) -> None:
        self.recover_button.setEnabled(True)
        self.message.setStyleSheet("")
        self.message.setText("\n".join(lines))
        self.scan_output_folder()

    def request_resume(self) -> None:
        """Continue the chosen interrupted session into the output file (checked first)."""
        problem = check_output(self.output.text())
        if self.interrupted_choice.currentData() is None:
            problem = "Choose the interrupted session to resume."
        if problem:
            self.show_error(problem)
            return
        self.message.clear()
        self.resume_requested.emit(self.interrupted_choice.currentData(),
                                   Path(self.output.text().strip()).expanduser())

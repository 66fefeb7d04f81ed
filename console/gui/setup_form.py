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
import re
import threading
import tomllib
from pathlib import Path

import tomli_w
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QFileDialog, QFormLayout, QGroupBox,
                               QHBoxLayout, QLabel, QLineEdit, QPlainTextEdit, QProgressBar,
                               QPushButton, QSpinBox, QVBoxLayout, QWidget)

from core.errors import ConfigError, SessionFileError
from plugins import registry
from sessions import config as cfg
from sessions.resources import preset_names
from sessions.session_file import read_session

PSEUDONYM = re.compile(r"^[A-Za-z0-9_-]{1,32}$")

#: Glove sources the setup offers: config value -> (label, why it is unavailable or None).
GLOVES = {
    "simulated": ("Simulated participant", None),
    "dk1": ("SenseGlove DK1 (not available yet)",
            "a DK1 session cannot be assembled in this build: the glove layer (issue #5) has not "
            "landed a session builder for it"),
    "replay": ("Replay of a recording (not available yet)",
               "replaying a recording is not available in this build (issue #5)"),
}


def check_pseudonym(text: str) -> str | None:
    """Why ``text`` is not acceptable as a participant pseudonym, or None.

    A pseudonym is a code of letters, digits, ``-`` and ``_`` with at least one digit (for
    example P007); a word without digits, or anything with a space, is taken for a real name,
    which must never be stored in a session file.
    """
    text = text.strip()
    if not text:
        return "Enter the participant's pseudonym (a code such as P007)."
    if " " in text or not any(c.isdigit() for c in text):
        return (f"'{text}' looks like a real name. Enter a pseudonym with a number, such as P007; "
                "a participant's name must never be stored in a session file.")
    if not PSEUDONYM.match(text):
        return (f"'{text}' is not a valid pseudonym: use at most 32 letters, digits, - or _ "
                "(for example P007).")
    return None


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


def find_interrupted(folder: Path) -> list[tuple[Path, str, str, int]]:
    """Session files in ``folder`` that did not complete: status still "running" (the process
    died) or "aborted"; (path, participant, status, completed trials)."""
    found = []
    for path in sorted(folder.glob("*.h5")):
        try:
            data = read_session(path)
        except SessionFileError:
            continue
        status = data.attrs.get("status")
        if status in ("running", "aborted"):
            trials = data.tables.get("trials", {})
            done = int((trials["interrupted"] == 0).sum()) if trials else 0
            found.append((path, str(data.attrs.get("participant", "?")), status, done))
    return found


class SetupForm(QWidget):
    """The setup page. ``start_requested(config, path)`` when the experimenter clicks Start
    and everything checks out; ``resume_requested(old, new)`` to continue an interrupted
    session into the output file; ``review_requested(path)`` to open a file in the review."""

    start_requested = Signal(object, object)
    resume_requested = Signal(object, object)
    review_requested = Signal(object)
    _interrupted = Signal(object)  # from the folder-scanning thread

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
        form.addRow("Curriculum settings", self.settings)

        self.glove = QComboBox()
        for key, (label, unavailable) in GLOVES.items():
            self.glove.addItem(label, key)
            if unavailable:
                item = self.glove.model().item(self.glove.count() - 1)
                item.setEnabled(False)
                item.setToolTip(unavailable)
        self.realtime = QCheckBox("pace the simulated glove at 100 Hz (off: as fast as the CPU allows)")
        self.realtime.setChecked(True)
        glove_row = QVBoxLayout()
        glove_row.addWidget(self.glove)
        glove_row.addWidget(self.realtime)
        form.addRow("Glove", glove_row)

        self.model = QComboBox()
        self.model.addItems(preset_names())
        self.model.setToolTip("Model preset of the simulated participant and of the estimator")
        form.addRow("Model preset", self.model)
        self.seed = QSpinBox()
        self.seed.setRange(0, 2**31 - 1)
        form.addRow("Seed", self.seed)
        self.blocks = QSpinBox()
        self.blocks.setRange(1, 100)
        self.trials = QSpinBox()
        self.trials.setRange(1, 1000)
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
        self.review_interrupted = QPushButton("Review")
        self.review_interrupted.clicked.connect(
            lambda: self.review_requested.emit(self.interrupted_choice.currentData()))
        box = QVBoxLayout(self.interrupted_box)
        box.addWidget(self.interrupted_label)
        row = QHBoxLayout()
        row.addWidget(self.interrupted_choice, 1)
        row.addWidget(self.resume_button)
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
        self._interrupted.connect(self._show_interrupted, Qt.QueuedConnection)
        self._fill_from(cfg.resolve())
        self.suggest_output()

    # -- form <-> configuration ---------------------------------------------------------------
    def _fill_from(self, config) -> None:
        """Show a configuration's values in the form; ConfigError (form untouched) when the
        form cannot offer them."""
        curriculum = config["session.curriculum"]
        if self.curriculum.findText(curriculum) < 0:
            known = ", ".join(self.curriculum.itemText(i) for i in range(self.curriculum.count()))
            raise ConfigError(f"the config names curriculum '{curriculum}', which is not installed "
                              f"(known: {known})")
        source = config["glove.source"]
        if GLOVES[source][1]:
            raise ConfigError(f"the config asks for glove.source = \"{source}\", but {GLOVES[source][1]}")
        self.pseudonym.setText(config["session.participant"])
        self.curriculum.setCurrentText(curriculum)
        model = config["session.model"]
        if self.model.findText(model) < 0:
            self.model.addItem(model)  # a preset given as a .toml path
        self.model.setCurrentText(model)
        self.seed.setValue(int(config["session.seed"]))
        self.blocks.setValue(int(config["protocol.blocks"]))
        self.trials.setValue(int(config["protocol.trials_per_block"]))
        self.glove.setCurrentIndex(self.glove.findData(source))
        self.realtime.setChecked(bool(config["glove.realtime"]))
        settings = config["curriculum.settings"]
        self.settings.setPlainText(tomli_w.dumps(settings) if settings else "")

    def overrides(self) -> dict:
        """The form's values as dotted configuration keys (ConfigError for bad settings TOML)."""
        try:
            settings = tomllib.loads(self.settings.toPlainText())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"the curriculum settings are not valid TOML: {exc}") from None
        return {
            "session.participant": self.pseudonym.text().strip(),
            "session.curriculum": self.curriculum.currentText(),
            "session.model": self.model.currentText(),
            "session.seed": self.seed.value(),
            "protocol.blocks": self.blocks.value(),
            "protocol.trials_per_block": self.trials.value(),
            "glove.source": self.glove.currentData(),
            "glove.realtime": self.realtime.isChecked(),
            "curriculum.settings": settings,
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
    def show_error(self, text: str) -> None:
        self.message.setStyleSheet("color: #b00000; font-weight: bold")
        self.message.setText(text)

    def show_info(self, text: str) -> None:
        self.message.setStyleSheet("color: #205020")
        self.message.setText(text)

    def request_start(self) -> None:
        try:
            config, out = self.collect()
        except ConfigError as exc:
            self.show_error(str(exc))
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
            self._fill_from(cfg.load(path))
        except ConfigError as exc:
            self.show_error(str(exc))
            return
        self.suggest_output()
        self.show_info(f"Loaded {path}; the form's values override the file's.")

    def set_warming_up(self, text: str | None) -> None:
        """Show the start-up progress of the numba kernels; None when they are ready."""
        busy = text is not None
        self.warmup_label.setText(text or "")
        self.warmup_bar.setVisible(busy)
        self.start.setEnabled(not busy)

    def _glove_changed(self):
        self.realtime.setEnabled(self.glove.currentData() == "simulated")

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
        threading.Thread(target=lambda: self._interrupted.emit(find_interrupted(folder)),
                         name="scan-interrupted", daemon=True).start()

    def _show_interrupted(self, found) -> None:
        self.interrupted_choice.clear()
        if not found:
            self.interrupted_box.hide()
            return
        for path, who, status, n in found:
            how = "aborted" if status == "aborted" else "interrupted"
            self.interrupted_choice.addItem(f"{path.name}: participant {who}, {how} after {n} trials", path)
        self.interrupted_label.setText(
            f"{len(found)} session(s) here did not finish (aborted, or the program was closed "
            "or crashed). "
            "A simulated session can be resumed: the interrupted file is kept as it is and the "
            "session continues, with its own settings, in the output file above.")
        self.interrupted_box.show()

    def request_resume(self) -> None:
        """Continue the chosen interrupted session into the output file (checked first)."""
        problem = check_output(self.output.text())
        if problem:
            self.show_error(problem)
            return
        self.message.clear()
        self.resume_requested.emit(self.interrupted_choice.currentData(),
                                   Path(self.output.text().strip()).expanduser())

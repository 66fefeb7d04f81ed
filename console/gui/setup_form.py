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
from hardware.dk1.driver import find_ports
from plugins import registry
from sessions import config as cfg
from sessions.resources import preset_names
from sessions.session_file import read_session

PSEUDONYM = re.compile(r"^[A-Za-z0-9_-]{1,32}$")

#: Glove sources the setup offers: config value (glove.source) -> label.
GLOVES = {"simulated": "Simulated participant", "dk1": "SenseGlove DK1",
          "replay": "Replay of a recording (.mat, session .h5, .dk1raw)"}
AUTO_PORT = "find the DK1 by its USB id"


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
        for key, label in GLOVES.items():
            self.glove.addItem(label, key)
        self.realtime = QCheckBox("real time: 100 Hz of wall time (off: as fast as the CPU allows)")
        self.realtime.setChecked(True)
        self.port = QComboBox()
        self.port.setToolTip("serial port of the DK1 (/dev/ttyACM*; your user must be in group dialout)")
        refresh = QPushButton("Find ports")
        refresh.clicked.connect(self.refresh_ports)
        self.dk1_row = QWidget()
        dk1 = QHBoxLayout(self.dk1_row)
        dk1.setContentsMargins(0, 0, 0, 0)
        dk1.addWidget(QLabel("port"))
        dk1.addWidget(self.port, 1)
        dk1.addWidget(refresh)
        self.replay_path = QLineEdit()
        self.replay_path.setPlaceholderText("recording to play as the glove")
        browse_replay = QPushButton("Browse...")
        browse_replay.clicked.connect(self._browse_replay)
        self.replay_row = QWidget()
        replay = QHBoxLayout(self.replay_row)
        replay.setContentsMargins(0, 0, 0, 0)
        replay.addWidget(self.replay_path, 1)
        replay.addWidget(browse_replay)
        glove_row = QVBoxLayout()
        glove_row.addWidget(self.glove)
        glove_row.addWidget(self.dk1_row)
        glove_row.addWidget(self.replay_row)
        glove_row.addWidget(self.realtime)
        form.addRow("Glove", glove_row)
        self.refresh_ports()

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
        self._glove_changed()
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
        glove = config.data.get("glove", {})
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
        port = glove.get("dk1", {}).get("port")
        if port and self.port.findData(port) < 0:
            self.port.addItem(str(port), str(port))
        self.port.setCurrentIndex(self.port.findData(port) if port else 0)
        self.replay_path.setText(str(glove.get("replay", {}).get("path", "")))
        self.realtime.setChecked(bool(config["glove.realtime"]))
        settings = config["curriculum.settings"]
        self.settings.setPlainText(tomli_w.dumps(settings) if settings else "")

    def overrides(self) -> dict:
        """The form's values as dotted configuration keys (ConfigError for bad settings TOML)."""
        try:
            settings = tomllib.loads(self.settings.toPlainText())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"the curriculum settings are not valid TOML: {exc}") from None
        glove = {"glove.source": self.glove.currentData(), "glove.realtime": self.realtime.isChecked()}
        if glove["glove.source"] == "dk1" and self.port.currentData():
            glove["glove.dk1.port"] = self.port.currentData()
        if glove["glove.source"] == "replay":
            if not self.replay_path.text().strip():
                raise ConfigError("Choose the recording to replay as the glove.")
            glove["glove.replay.path"] = self.replay_path.text().strip()
        return {
            "session.participant": self.pseudonym.text().strip(),
            "session.curriculum": self.curriculum.currentText(),
            "session.model": self.model.currentText(),
            "session.seed": self.seed.value(),
            "protocol.blocks": self.blocks.value(),
            "protocol.trials_per_block": self.trials.value(),
            "curriculum.settings": settings,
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
        self.resume_button.setEnabled(not busy)

    def _glove_changed(self):
        kind = self.glove.currentData()
        self.dk1_row.setVisible(kind == "dk1")
        self.replay_row.setVisible(kind == "replay")
        self.realtime.setVisible(kind != "dk1")

    def refresh_ports(self) -> None:
        """List the serial ports with a DK1's USB id (the choice "by USB id" finds it at start)."""
        current = self.port.currentData()
        self.port.clear()
        self.port.addItem(AUTO_PORT, None)
        for device in find_ports():
            self.port.addItem(device, device)
        index = self.port.findData(current)
        self.port.setCurrentIndex(max(index, 0))

    def _browse_replay(self):
        path, _ = QFileDialog.getOpenFileName(self, "Recording to replay", "",
                                              "Recordings (*.mat *.h5 *.dk1raw)")
        if path:
            self.replay_path.setText(path)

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
        threading.Thread(target=self._scan, args=(folder,), name="scan-interrupted", daemon=True).start()

    def _scan(self, folder: Path) -> None:
        found = find_interrupted(folder)
        try:
            self._interrupted.emit(found)
        except RuntimeError:  # the form was closed while the folder was read
            pass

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

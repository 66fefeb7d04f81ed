"""The setup form's row of settings for one glove source, generated from the source's own
declaration (:meth:`hardware.source.GloveSource.settings`: name, type, default, help), so that
a glove source added as a plugin gets its row without any edit here.

Each setting gets a widget by its kind: true/false a check box; the source's
``device_setting`` (e.g. the DK1's serial port) a list of :meth:`list_devices` with a refresh
button, headed by ``no_device_text`` when the setting may be left out; one of its
``file_settings`` a text field with a Browse button; anything else a text field that shows the
default. Only what the experimenter gives is passed on (:meth:`GloveRow.values`), so the
source's defaults stay the source's; the values are checked by the one settings schema when
the session is built, and a mistake puts the cursor in the field it concerns
(:meth:`GloveRow.widget`).
"""
from __future__ import annotations

from PySide6.QtWidgets import (QCheckBox, QComboBox, QFileDialog, QFormLayout, QHBoxLayout,
                               QLineEdit, QPushButton, QWidget)

from core.errors import ConfigError


class GloveRow(QWidget):
    """The settings of glove source ``cls`` registered as ``name`` (its ``[glove.<name>]``)."""

    def __init__(self, name: str, cls, parent=None):
        super().__init__(parent)
        self.name = name
        self.cls = cls
        self.declared = {s.name: s for s in cls.settings()}
        self._kinds = {name: s.as_setting().kind for name, s in self.declared.items()}
        self._widgets: dict[str, QWidget] = {}
        layout = QFormLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        for setting in self.declared.values():
            layout.addRow(setting.name, self._make(setting))

    # -- building -----------------------------------------------------------------------------
    def _make(self, setting) -> QWidget:
        kind = self._kinds[setting.name]
        tip = setting.help or setting.describe_type()
        if setting.name == self.cls.device_setting:
            box = QComboBox()
            box.setToolTip(tip)
            self._widgets[setting.name] = box
            self.refresh_devices()
            find = QPushButton("Find devices")
            find.clicked.connect(self.refresh_devices)
            return self._beside(box, find)
        if kind == "bool":
            check = QCheckBox(setting.help)
            check.setChecked(bool(setting.default) if not setting.required else False)
            self._widgets[setting.name] = check
            return check
        edit = QLineEdit()
        edit.setToolTip(tip)
        edit.setPlaceholderText(setting.help if setting.required or setting.default is None
                                else f"{setting.default}  ({setting.help or setting.describe_type()})")
        self._widgets[setting.name] = edit
        if setting.name in self.cls.file_settings:
            browse = QPushButton("Browse...")
            browse.clicked.connect(lambda: self._browse(edit, setting))
            return self._beside(edit, browse)
        return edit

    @staticmethod
    def _beside(main: QWidget, button: QPushButton) -> QWidget:
        row = QWidget()
        layout = QHBoxLayout(row)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(main, 1)
        layout.addWidget(button)
        return row

    def _browse(self, edit: QLineEdit, setting) -> None:
        path, _ = QFileDialog.getOpenFileName(self, setting.help or setting.name, "", self.cls.file_filter)
        if path:
            edit.setText(path)

    def refresh_devices(self) -> None:
        """List what the source could open now (:meth:`list_devices`), keeping the choice."""
        box = self._widgets[self.cls.device_setting]
        current = box.currentData()
        box.clear()
        if not self.declared[self.cls.device_setting].required:
            box.addItem(self.cls.no_device_text, None)
        for device in self.cls.list_devices():
            box.addItem(device, device)
        box.setCurrentIndex(max(box.findData(current), 0))

    # -- values -------------------------------------------------------------------------------
    def widget(self, key: str) -> QWidget | None:
        """The widget holding setting ``key``, or None."""
        return self._widgets.get(key)

    def values(self) -> dict:
        """The settings the experimenter gave (others keep the source's defaults); ConfigError
        naming the setting for a required one left empty or a number that is not one."""
        out = {}
        for key, setting in self.declared.items():
            w = self._widgets[key]
            kind = self._kinds[key]
            if isinstance(w, QCheckBox):
                if setting.required or w.isChecked() != bool(setting.default):
                    out[key] = w.isChecked()
                continue
            text = (w.currentData() or "") if isinstance(w, QComboBox) else w.text().strip()
            if not text:
                if setting.required:
                    raise ConfigError(f"Choose {setting.help or key}.")
                continue
            try:
                out[key] = int(text) if kind == "int" else float(text) if kind == "number" else text
            except ValueError:
                raise ConfigError(f"{self.cls.label}: '{key}' must be {setting.describe_type()}, "
                                  f"got {text!r}") from None
        return out

    def set_values(self, table: dict) -> None:
        """Show a configuration's ``[glove.<name>]`` table; settings it leaves out are reset."""
        for key, setting in self.declared.items():
            w = self._widgets[key]
            value = table.get(key)
            if isinstance(w, QCheckBox):
                w.setChecked(bool(value if key in table else (setting.default if not setting.required else False)))
            elif isinstance(w, QComboBox):
                if value is not None and w.findData(str(value)) < 0:
                    w.addItem(str(value), str(value))
                w.setCurrentIndex(w.findData(str(value)) if value is not None else 0)
            else:
                w.setText("" if value is None else str(value))

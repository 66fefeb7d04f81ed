"""Entry point of the GUI: ``curriculum-console`` without a subcommand calls :func:`run_gui`."""
from __future__ import annotations

import sys


def make_app():
    """The QApplication (the existing one when there is one) with the console's settings."""
    import pyqtgraph as pg
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Curriculum Console")
    pg.setConfigOptions(antialias=False)  # plots repaint about 3 x faster (see console.gui.plots)
    return app


def run_gui() -> int:
    """Open the main window and run the event loop until it closes; the exit status."""
    from console.gui.main_window import MainWindow

    app = make_app()
    window = MainWindow()
    window.show()
    return int(app.exec())

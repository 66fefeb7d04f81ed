"""The experimenter console: a PySide6 + pyqtgraph GUI over :class:`sessions.runner.SessionRunner`.

Modules: ``app`` (entry point), ``main_window`` (setup, session controls, plots, event log),
``setup_form`` (session setup and its checks), ``wizard`` (calibration), ``game_view`` (the
participant's game), ``plots`` (live skill plots), ``review`` (finished session files),
``bridge`` (runner thread to Qt signals), ``glove_monitor`` (glove I/O while calibrating),
``warmup`` (numba kernels compiled at start-up), ``screenshots`` (docs/screenshots/).

Threading rule: the runner, the glove, the estimator and the planner run in their own
threads; the GUI thread only reads ``runner.snapshot()`` (60 Hz) and receives the runner's
news as queued Qt signals.
"""

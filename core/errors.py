"""Domain exceptions. Messages tell the experimenter what to do, not just what failed."""


class ConsoleError(Exception):
    """Base of every error we raise on purpose; the command line prints it as one line."""


class CalibrationError(ConsoleError):
    """A calibration cannot be turned into a usable mapping.

    ``postures`` names the postures the participant should form again (may be empty when the
    problem is not tied to one posture).
    """

    def __init__(self, message: str, postures: tuple[str, ...] = ()):
        super().__init__(message)
        self.postures = tuple(postures)


class ConfigError(ConsoleError):
    """A configuration value is missing, of the wrong type or out of range; names the key."""


class PluginError(ConsoleError):
    """A curriculum plugin is unknown, failed to load, raised or broke its contract."""


class SessionFileError(ConsoleError):
    """A session file is missing, not a session file, or damaged beyond what can be read."""


class SessionAborted(ConsoleError):
    """The experimenter aborted the session; everything recorded so far is in the file."""


class NotASessionFile(SessionFileError):
    """An HDF5 file that is not a Curriculum Console session file (another program's data)."""


class EstimatorError(ConsoleError):
    """The skill estimator cannot run on what it was given (mapping, settings, checkpoint)."""


class MissingExtraError(ConsoleError):
    """An optional dependency of a command is not installed; the message says which extra."""


def require(module: str, extra: str, what: str):
    """Import ``module`` or raise :class:`MissingExtraError` naming the ``extra`` to install.

    ``what`` is the feature that needs it, e.g. "analyze" -> "analyze needs the stats extra:
    pip install curriculum-console[stats]".
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{what} needs the {extra} extra: "
                                f"pip install curriculum-console[{extra}]") from None

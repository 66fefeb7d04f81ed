"""Optional extras (``stats``, ``fit``, ``cluster``): import them with one clear line when missing."""
from __future__ import annotations

import importlib

from core.errors import ConsoleError


class MissingExtraError(ConsoleError):
    """An optional dependency of a command is not installed; the message says which extra."""


class AnalysisError(ConsoleError):
    """Sessions cannot be analysed as asked (no trials, no mapping, nothing to compare)."""


def require(module: str, extra: str, what: str):
    """Import ``module`` or raise :class:`MissingExtraError` naming the ``extra`` to install.

    ``what`` is the feature that needs it, e.g. "analyze" -> "analyze needs the stats extra:
    pip install curriculum-console[stats]".
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{what} needs the {extra} extra: "
                                f"pip install curriculum-console[{extra}]") from None

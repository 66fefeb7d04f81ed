"""Optional extras (``stats``, ``fit``, ``cluster``): import them with one clear line when missing."""
from __future__ import annotations

from core.errors import ConsoleError, MissingExtraError, require

__all__ = ["AnalysisError", "MissingExtraError", "require"]


class AnalysisError(ConsoleError):
    """Sessions cannot be analysed as asked (no trials, no mapping, nothing to compare)."""

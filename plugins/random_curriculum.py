"""The random curriculum: every admissible next target with equal probability (the paper's
control condition)."""
from __future__ import annotations

from core.curriculum import Curriculum, Decision, PlanContext, random_decision
from core.settings import validate_table


class RandomCurriculum(Curriculum):
    """Uniform over the three targets other than the current one; takes no settings."""

    name = "random"

    def __init__(self, settings: dict | None = None):
        super().__init__(settings)
        validate_table(self.settings, {}, "curriculum.settings.")  # it takes none

    def choose(self, context: PlanContext) -> Decision:
        return random_decision(context.current, context.seed)

"""Goal grounders: the instruction's words to the goal the agent plans for (see ``base``)."""

from uamcts.models.grounders.base import (
    DEFAULT_GROUNDER,
    DEFAULT_THRESHOLD,
    GROUNDER_NAMES,
    GoalGrounder,
    Grounding,
    MAX_INSTRUCTION_CHARS,
    NotUnderstoodError,
    grounder_class,
    make_grounder,
    nearest_goals,
    normalise_goal,
)

__all__ = ["DEFAULT_GROUNDER", "DEFAULT_THRESHOLD", "GROUNDER_NAMES", "GoalGrounder", "Grounding",
           "MAX_INSTRUCTION_CHARS", "NotUnderstoodError", "grounder_class", "make_grounder",
           "nearest_goals", "normalise_goal"]

"""Progress scorers Phi(s): ``make_scorer(name, **kw)`` with name in :data:`SCORER_NAMES`.

``oracle`` (PRIVILEGED checklist progress plus calibrated noise), ``openai`` (any
OpenAI-compatible endpoint, image as a data URL), ``hf`` (a local transformers VLM directory),
``learned`` (a small ensemble trained here on the task family: :mod:`.learned`);
per-trajectory isotonic calibration and the VOC metric in :mod:`.calibration`.
"""

from uamcts.models.scorers.base import (
    BINS,
    SCORER_NAMES,
    ScorerBackend,
    make_scorer,
    register_scorer,
    scorer_class,
)
from uamcts.models.scorers.calibration import TrajectoryCalibrator, calibrate_trajectory, mean_voc, voc

__all__ = [
    "BINS",
    "SCORER_NAMES",
    "ScorerBackend",
    "TrajectoryCalibrator",
    "calibrate_trajectory",
    "make_scorer",
    "mean_voc",
    "register_scorer",
    "scorer_class",
    "voc",
]

"""Per-trajectory monotonic calibration of progress, and the value-order correlation (VOC).

Progress along a trajectory that makes headway should not go down; as in the paper, the raw
scores of one trajectory are replaced by their isotonic (monotone non-decreasing) regression on
time, clipped to [0, 1] (scikit-learn's pool-adjacent-violators).

``voc(values, times)`` is the metric of GVL (Ma et al., 2024): the Spearman rank correlation of
predicted progress with time along expert trajectories (1: perfectly ordered).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def calibrate_trajectory(
    values: Sequence[float], times: Sequence[float] | None = None, *, weights: Sequence[float] | None = None
) -> np.ndarray:
    """The isotonic (non-decreasing in time) fit of one trajectory's progress values, in [0, 1].

    ``weights`` (for example 1 / (u_vlm + eps)) let confident scores pull harder.
    """
    from sklearn.isotonic import IsotonicRegression

    y = np.asarray(values, dtype=np.float64)
    if y.ndim != 1:
        raise ValueError("values must be one-dimensional")
    if len(y) <= 1:
        return np.clip(y, 0.0, 1.0)
    t = np.arange(len(y), dtype=np.float64) if times is None else np.asarray(times, dtype=np.float64)
    if t.shape != y.shape:
        raise ValueError("times and values must have the same length")
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    iso = IsotonicRegression(y_min=0.0, y_max=1.0, increasing=True, out_of_bounds="clip")
    return iso.fit_transform(t, y, sample_weight=w)


class TrajectoryCalibrator:
    """Calibrates progress online along one trajectory (an episode, or one imagined rollout).

    ``add(phi)`` appends a raw score and returns the calibrated value of the latest step;
    :meth:`values` returns the whole calibrated trajectory.
    """

    def __init__(self) -> None:
        self._raw: list[float] = []
        self._w: list[float] = []

    def add(self, phi: float, weight: float = 1.0) -> float:
        self._raw.append(float(phi))
        self._w.append(float(weight))
        return float(self.values()[-1])

    def values(self) -> np.ndarray:
        return calibrate_trajectory(self._raw, weights=self._w)

    def reset(self) -> None:
        self._raw.clear()
        self._w.clear()

    def __len__(self) -> int:
        return len(self._raw)


def voc(values: Sequence[float], times: Sequence[float] | None = None) -> float:
    """Spearman correlation of ``values`` with ``times`` (default: their order); 0 if undefined."""
    from scipy.stats import spearmanr

    y = np.asarray(values, dtype=np.float64)
    t = np.arange(len(y), dtype=np.float64) if times is None else np.asarray(times, dtype=np.float64)
    if len(y) < 2 or np.ptp(y) == 0 or np.ptp(t) == 0:
        return 0.0
    r = spearmanr(t, y).statistic
    return float(r) if np.isfinite(r) else 0.0


def mean_voc(trajectories: Sequence[Sequence[float]]) -> float:
    """The mean VOC over trajectories (each in time order), as GVL reports it."""
    if not trajectories:
        raise ValueError("no trajectories")
    return float(np.mean([voc(v) for v in trajectories]))

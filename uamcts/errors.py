"""The typed exception hierarchy of uamcts.

Every error the package raises on purpose derives from :class:`UamctsError`. The CLI turns any of
them into one line on stderr and exit code 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Iterable


class UamctsError(Exception):
    """Base of every deliberate uamcts error."""


class ConfigError(UamctsError, ValueError):
    """A configuration value is out of range or inconsistent."""


class UnknownNameError(ConfigError, KeyError):
    """A name (task, layout, robot, camera, method, backend, ...) is not one of the valid ones."""

    def __init__(self, kind: str, name: object, valid: Iterable[str]):
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return self.args[0]


class SceneError(UamctsError):
    """A scene could not be built or sampled (for example no valid placement after resampling)."""


class CheckpointError(UamctsError):
    """A checkpoint is missing, damaged, or was made for another scene vocabulary."""


class BackendError(UamctsError):
    """A model backend (LLM / VLM endpoint, local model) could not be used."""


class DatasetError(UamctsError):
    """A dataset is missing, damaged, or does not match the scene vocabulary."""

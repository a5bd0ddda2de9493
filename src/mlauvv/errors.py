"""One error hierarchy for everything mlauvv refuses.

Every message names its culprit (a file, a row, a frame, a plugin) so that a user can act on
it without reading a traceback. The CLI prints ``str(error)`` and exits non-zero.
"""

from __future__ import annotations


class MlauvvError(Exception):
    """Base of every error mlauvv raises on purpose."""


class ConfigError(MlauvvError, ValueError):
    """A parameter, option or specification string is invalid."""


class InputError(MlauvvError, ValueError):
    """An array or value handed to an algorithm has the wrong shape, dtype or content."""


class PluginError(MlauvvError):
    """A plugin is unknown, registered twice, or does not implement its role."""


class UnknownPluginError(PluginError, LookupError):
    """A name that no plugin of the requested space carries."""

    def __init__(self, space: str, name: str, valid: list[str]):
        self.space, self.name, self.valid = space, name, valid
        listed = ", ".join(valid) if valid else "(none registered)"
        what = "space" if space == "space" else f"{space} plugin"
        super().__init__(f"unknown {what} {name!r}; valid names: {listed}")

    def __str__(self) -> str:  # LookupError would quote the message otherwise
        return self.args[0]


class DataError(MlauvvError):
    """A flight, image, table or other data file is missing, unreadable or inconsistent."""

    def __init__(self, message: str, *, path: object | None = None):
        self.path = path
        super().__init__(message)


class ImageReadError(DataError):
    """An image file is missing, truncated, corrupt or of an unexpected size."""


class GeoreferenceError(DataError):
    """A reference image has no usable georeference."""


class ModelFileError(DataError):
    """A saved model file is corrupt, truncated, foreign or of an unsupported version."""


class RecordingError(DataError):
    """An MCAP run file is corrupt, truncated or not an mlauvv run."""

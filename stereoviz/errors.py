"""The one error hierarchy of stereoviz.

Every message names the file, topic or field, what was expected and what was found. The CLI turns
any ``StereovizError`` into one line on stderr and exit code 1.
"""

from __future__ import annotations


class StereovizError(Exception):
    """Base class of every error stereoviz raises on purpose."""


class RecordingError(StereovizError):
    """A recording (MCAP file) or one of its messages cannot be read or is inconsistent."""


class ModelError(StereovizError):
    """A model file (ONNX detector, XGBoost regressor) is missing, malformed or unsupported."""


class ConfigError(StereovizError):
    """A layout, parameter file, CSV or command-line value is invalid."""


class RecordingWarning(UserWarning):
    """Something in a recording was skipped or repaired; processing goes on."""

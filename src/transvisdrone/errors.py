"""Exceptions for bad user input. The CLI prints them as one line and exits with code 2."""


class TransVisDroneError(Exception):
    """Base class: an error the user can fix (bad file, bad option, bad data)."""


class ConfigError(TransVisDroneError, ValueError):
    """A configuration value is missing, unknown or out of range."""


class WeightsError(TransVisDroneError):
    """A weights or checkpoint file is missing, corrupt, truncated or of a foreign format."""


class DataError(TransVisDroneError):
    """A dataset, video, frame folder or label file is missing or malformed."""

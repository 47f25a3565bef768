"""Error types of the models package: each carries one line a user can act on."""


class ConfigError(ValueError):
    """A configuration file (or value) is not what is allowed.

    The message names the file, the key, the value and what is allowed.
    """


class ModelError(Exception):
    """The model cannot answer this request (outside its physics or its validity)."""


class StretchLimitError(ModelError):
    """The stretch reached the Gent locking limit, where the model has no answer."""


class LinearisationError(ModelError):
    """An equivalent linearisation gave no real frequency (ω² <= 0): the method fails here."""


class NoConvergenceError(ModelError):
    """An iterative solution did not converge; no value is returned in its place."""

"""Exception classes of enginedyn; each also subclasses the matching built-in."""


class ConfigError(ValueError):
    """A configuration file or override is malformed, incomplete or physically impossible."""


class ModelError(ValueError):
    """A model cannot be built from an otherwise valid configuration."""


class InputError(ValueError):
    """A command-line argument or data file (e.g. a speed trace) is invalid."""


class SolverError(RuntimeError):
    """A numerical solver failed."""


class ConvergenceError(SolverError):
    """A solver did not converge; ``result`` holds what it has, marked unconverged."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result

"""Exception and warning classes of enginedyn (each exception also subclasses the matching built-in);
the solvers' failure policy."""

import warnings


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


class ConvergenceWarning(UserWarning):
    """A solver did not converge and, with ``on_failure="warn"``, returned its unconverged result."""


#: The values of a solver's ``on_failure`` argument.
FAILURE_POLICIES = ("raise", "warn", "ignore")


def check_failure_policy(on_failure: str) -> str:
    """Validate an ``on_failure`` argument before a solver starts.

    Parameters
    ----------
    on_failure : {"raise", "warn", "ignore"}
        What a solver does when it does not converge.

    Returns
    -------
    str
        ``on_failure`` itself.

    Raises
    ------
    ValueError
        For any other value; the message names ``on_failure``.
    """
    if not isinstance(on_failure, str) or on_failure not in FAILURE_POLICIES:
        raise ValueError(f"on_failure: expected one of {', '.join(map(repr, FAILURE_POLICIES))}, got {on_failure!r}")
    return on_failure


def apply_failure_policy(result, on_failure: str, message: str, stacklevel: int = 3):
    """What a solver does with the unconverged ``result``: raise, warn or return it silently.

    Parameters
    ----------
    result
        The solver's result, marked unconverged (``None`` if it has none).
    on_failure : {"raise", "warn", "ignore"}
        ``"raise"``: raise :class:`ConvergenceError` ``(message, result)``; ``"warn"``: issue
        :class:`ConvergenceWarning` ``message`` and return ``result``; ``"ignore"``: return ``result``.
    message : str
        Why the solver failed, one line.
    stacklevel : int
        Passed to :func:`warnings.warn`; the default 3 points at the caller of the solver that
        calls this function.

    Returns
    -------
    object
        ``result`` (with ``"warn"`` or ``"ignore"``).

    Raises
    ------
    ConvergenceError
        With ``on_failure="raise"``.
    ValueError
        For an ``on_failure`` not in :data:`FAILURE_POLICIES`.
    """
    if check_failure_policy(on_failure) == "raise":
        raise ConvergenceError(message, result)
    if on_failure == "warn":
        warnings.warn(message, ConvergenceWarning, stacklevel=stacklevel)
    return result

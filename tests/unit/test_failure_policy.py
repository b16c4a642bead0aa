"""The solvers' failure policy: on_failure = raise, warn or ignore."""

import inspect
import warnings

import pytest

import enginedyn
from enginedyn.errors import FAILURE_POLICIES, apply_failure_policy, check_failure_policy


def test_raise_carries_the_result():
    result = object()
    with pytest.raises(enginedyn.ConvergenceError, match="did not converge") as info:
        apply_failure_policy(result, "raise", "did not converge")
    assert info.value.result is result


def _solver(on_failure):
    """A solver that always fails, as the solvers call the policy."""
    return apply_failure_policy("unconverged", on_failure, "did not converge")


def test_warn_returns_the_result_with_a_convergence_warning():
    line = inspect.currentframe().f_lineno + 2
    with pytest.warns(enginedyn.ConvergenceWarning, match="did not converge") as record:
        assert _solver("warn") == "unconverged"
    assert issubclass(enginedyn.ConvergenceWarning, UserWarning)
    assert (record[0].filename, record[0].lineno) == (__file__, line)  # the line that called the solver


def test_ignore_returns_the_result_silently():
    result = object()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert apply_failure_policy(result, "ignore", "did not converge") is result


@pytest.mark.parametrize("value", ["rase", "Raise", "", None, True])
def test_bad_policy_names_the_argument(value):
    with pytest.raises(ValueError, match="on_failure"):
        check_failure_policy(value)
    with pytest.raises(ValueError, match="on_failure"):
        apply_failure_policy(None, value, "did not converge")


def test_policies():
    assert FAILURE_POLICIES == ("raise", "warn", "ignore")
    assert all(check_failure_policy(p) == p for p in FAILURE_POLICIES)

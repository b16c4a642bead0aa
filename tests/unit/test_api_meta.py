"""Meta-tests of the public API: every keyword argument is documented, none is swallowed, and
every result has the same methods.

The public callables are the functions of ``enginedyn.__all__`` and the public methods of the
result classes; a keyword argument is documented when its name heads an entry of the numpydoc
"Parameters" section of the docstring (``name : type`` or ``name``, several names joined by commas).
"""

from __future__ import annotations

import dataclasses
import inspect
import re

import pytest

import enginedyn
from enginedyn.analysis.frequency_response import ResponseCurve
from enginedyn.batch import BatchReport

#: Result classes of ``enginedyn.__all__``.
RESULTS = (enginedyn.Branch, enginedyn.FoldCurve, enginedyn.EngineMap, enginedyn.MisfireEstimate, enginedyn.ModalResult, enginedyn.PeriodicOrbit,
           enginedyn.Sensitivities, enginedyn.SimulationResult, enginedyn.Trace)
#: All result classes, also those the package exports from its modules only.
ALL_RESULTS = RESULTS + (BatchReport, ResponseCurve)

#: The analyses of ``enginedyn.__all__``: each takes ``config`` (a Config or an EngineModel) first
#: and ``parameters=`` (dotted key -> value).
ANALYSES = {"continuation", "continue_special_point", "switch_branch", "energy_balance_speed", "identify_misfire",
            "linearize", "modes", "sensitivity", "simulate", "steady_state"}
#: The analyses that can fail to converge: they take ``on_failure="raise" | "warn" | "ignore"``.
FALLIBLE = {"continuation", "continue_special_point", "switch_branch", "identify_misfire", "sensitivity", "simulate",
            "steady_state"}
#: Argument names replaced by the uniform ones.
RENAMED = {"tol": "tolerance", "max_iter": "max_iterations", "raise_on_failure": "on_failure"}

BOGUS = "not_an_argument"


def _public_callables() -> dict[str, object]:
    """``{name: callable}``: functions of ``enginedyn.__all__``, then ``Class.method`` of the results
    (inherited methods included)."""
    found = {}
    for name in enginedyn.__all__:
        obj = getattr(enginedyn, name)
        if inspect.isfunction(obj):
            found[name] = obj
    for cls in ALL_RESULTS:
        for attr, member in {a: m for base in reversed(cls.__mro__[:-1]) for a, m in vars(base).items()}.items():
            if attr.startswith("_"):
                continue
            if isinstance(member, (classmethod, staticmethod)):
                found[f"{cls.__name__}.{attr}"] = getattr(cls, attr)
            elif inspect.isfunction(member):
                found[f"{cls.__name__}.{attr}"] = member
    return found


CALLABLES = _public_callables()


def _keyword_parameters(func) -> list[str]:
    """Parameters that can be passed by keyword (``self`` excluded)."""
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    names = [p.name for p in inspect.signature(func).parameters.values() if p.kind in kinds]
    return names[1:] if names[:1] == ["self"] else names


def _documented(func) -> set[str]:
    """Names with an entry in the "Parameters" section of ``func``'s numpydoc docstring."""
    doc = inspect.getdoc(func) or ""
    match = re.search(r"^Parameters\n-+\n(.*?)(?=^\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    if not match:
        return set()
    names = set()
    for line in match.group(1).splitlines():
        if line and not line[0].isspace():
            names.update(n.strip().lstrip("*") for n in line.split(" : ")[0].split(","))
    return names


def _cases(names=None):
    for name, func in CALLABLES.items():
        if names is None or name in names:
            yield pytest.param(func, id=name)


def test_the_callables_are_found():
    assert {"simulate", "modes", "linearize", "SimulationResult.save", "PeriodicOrbit.load", "Trace.to_pandas",
            "BatchReport.summary"} <= set(CALLABLES)
    assert ANALYSES <= set(CALLABLES) and FALLIBLE <= ANALYSES


@pytest.mark.parametrize("func", list(_cases()))
def test_every_keyword_argument_is_documented(func):
    missing = [name for name in _keyword_parameters(func) if name not in _documented(func)]
    assert not missing, f"{func.__qualname__}: not in the Parameters section of its docstring: {', '.join(missing)}"


@pytest.mark.parametrize("func", list(_cases()))
def test_an_unknown_keyword_is_a_type_error(func):
    parameters = inspect.signature(func).parameters
    kinds = [p.kind for p in parameters.values()]
    assert inspect.Parameter.VAR_KEYWORD not in kinds, f"{func.__qualname__} swallows unknown keywords (**kwargs)"
    args = (None,) if next(iter(parameters), None) == "self" else ()  # a method, unbound: any instance will do
    with pytest.raises(TypeError, match=f"unexpected keyword argument '{BOGUS}'"):
        func(*args, **{BOGUS: 1})


@pytest.mark.parametrize("func", list(_cases()))
def test_uniform_argument_names(func):
    old = [name for name in inspect.signature(func).parameters if name in RENAMED]
    assert not old, f"{func.__qualname__}: " + ", ".join(f"{n} is called {RENAMED[n]}" for n in old)


@pytest.mark.parametrize("func", list(_cases(ANALYSES)))
def test_analyses_take_a_config_or_model_and_parameters(func):
    parameters = inspect.signature(func).parameters
    first = next(iter(parameters.values()))
    assert (first.name, first.annotation) == ("config", "Config | EngineModel")
    assert parameters["parameters"].kind is inspect.Parameter.KEYWORD_ONLY and parameters["parameters"].default is None


@pytest.mark.parametrize("func", list(_cases(FALLIBLE)))
def test_fallible_analyses_take_the_failure_policy(func):
    on_failure = inspect.signature(func).parameters["on_failure"]
    assert on_failure.kind is inspect.Parameter.KEYWORD_ONLY and on_failure.default == "raise"


@pytest.mark.parametrize("cls", ALL_RESULTS, ids=lambda c: c.__name__)
def test_every_result_has_the_uniform_methods(cls):
    fields = {f.name for f in dataclasses.fields(cls)}
    for name in ("summary", "to_dict", "to_pandas", "save"):
        assert name not in fields and inspect.isfunction(inspect.getattr_static(cls, name)), f"{cls.__name__}.{name}"
    assert isinstance(inspect.getattr_static(cls, "load"), classmethod), f"{cls.__name__}.load"
    assert inspect.signature(cls.save).return_annotation == "Path", f"{cls.__name__}.save returns the Path written"

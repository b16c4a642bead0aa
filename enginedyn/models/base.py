"""EngineModel: named states, parameter vector and CasADi functions of one engine (docs/model.md section 5)."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import lru_cache
from types import SimpleNamespace
from typing import Mapping

import casadi as ca
import numpy as np

from ..config import Config
from ..errors import ModelError
from ..physics.energy import EnergyBalance
from ..solvers.collocation import BufferedCall
from . import flexible, rigid
from .parameters import Structure, parameter_table, structure_of
from .terms import build_terms


@dataclass(frozen=True, eq=False)
class ModelFunctions:
    """The symbolic part of a model, shared by every config of one structure."""

    structure: Structure
    coordinate_names: tuple[str, ...]
    velocity_names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    rhs: ca.Function  # (x, p) -> x_dot, x = [q; v]
    mass: ca.Function  # (x, p) -> diagonal of M(q)
    force: ca.Function  # (x, p) -> f(q, v) with M v_dot = f
    outputs: ca.Function  # (x, p) -> named outputs
    derived: ca.Function  # (p) -> named derived quantities
    internal_accelerations: ca.Function  # ([internal angles; v], p) -> v_dot; flexible: [theta_j - psi, psi]
    x: ca.SX = field(repr=False)
    p: ca.SX = field(repr=False)


@dataclass(frozen=True)
class EngineModel:
    """An engine model: ``x_dot = rhs(x, p)`` with ``x = [angles; speeds]``.

    Attributes
    ----------
    config
        The validated config the parameter values come from.
    functions
        Structure-level CasADi functions (cached; never rebuilt for new numbers).
    p0
        Parameter vector of ``config`` (SI), ordered as ``parameter_names``.
    """

    config: Config
    functions: ModelFunctions
    p0: np.ndarray

    # --- names -------------------------------------------------------------------------------
    @property
    def kind(self) -> str:
        return self.functions.structure.model

    @property
    def cylinders(self) -> int:
        return self.functions.structure.cylinders

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Angles [rad]: ``theta`` (rigid) or ``theta_1..theta_N, psi`` (flexible)."""
        return self.functions.coordinate_names

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.functions.coordinate_names + self.functions.velocity_names

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.functions.parameter_names

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.functions.outputs.name_out())

    @property
    def nq(self) -> int:
        return len(self.functions.coordinate_names)

    @property
    def nx(self) -> int:
        return 2 * self.nq

    # --- CasADi functions ------------------------------------------------------------------
    @property
    def rhs(self) -> ca.Function:
        return self.functions.rhs

    @property
    def outputs(self) -> ca.Function:
        return self.functions.outputs

    # --- parameters ------------------------------------------------------------------------
    def parameters(self, updates: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector with some entries replaced by dotted key."""
        p = self.p0.copy()
        for key, value in (updates or {}).items():
            p[self.parameter_index(key)] = float(value)
        return p

    def section(self, name: str, p=None) -> SimpleNamespace:
        """The entries ``name.*`` of a parameter vector by attribute, e.g. ``section("engine").bore``.

        Parameters
        ----------
        name : str
            A config section: ``engine``, ``crankshaft``, ``load`` or ``operating_point``.
        p : array_like, optional
            A parameter vector ordered as ``parameter_names`` (default ``p0``).

        Returns
        -------
        types.SimpleNamespace
            The values [SI] by the key's remainder (``load.vehicle.mass`` as ``"vehicle.mass"``).
        """
        prefix = name + "."
        values = self.p0 if p is None else p
        return SimpleNamespace(**{key[len(prefix):]: float(v) for key, v in zip(self.parameter_names, values)
                                  if key.startswith(prefix)})

    def parameter_index(self, key: str) -> int:
        try:
            return self.functions.parameter_names.index(key)
        except ValueError:
            raise ModelError(f"{key!r} is not a parameter of this model; parameters: {', '.join(self.parameter_names)}") from None

    def value(self, key: str, p=None) -> float:
        """The entry of the parameter vector ``p`` (default ``p0``) for the dotted config ``key``."""
        return float((self.p0 if p is None else p)[self.parameter_index(key)])

    def energy_balance(self, p=None) -> EnergyBalance:
        """The mean torques of the cycle energy balance (Eq. 19) at the parameters ``p``."""
        p = self.p0 if p is None else np.asarray(p, dtype=float)
        d = self.derived(p)
        n = self.cylinders
        return EnergyBalance(
            p_eff=self.value("operating_point.mean_effective_pressure", p),
            swept_volume=d["swept_volume"],
            misfire=np.array([self.value(f"operating_point.misfire.{j + 1}", p) for j in range(n)]),
            constant=d["load_constant"],
            linear=d["load_linear"] + self.value("load.damping", p) + n * self.value("engine.cylinder_damping", p),
            quadratic=d["load_quadratic"],
        )

    # --- numeric evaluation -----------------------------------------------------------------
    def evaluate_rhs(self, x, p=None) -> np.ndarray:
        return np.asarray(self.rhs(x, self.p0 if p is None else p)).ravel()

    def evaluate_outputs(self, x, p=None) -> dict[str, np.ndarray]:
        """Named outputs at one state (vector) or many states (columns of an nx-by-m array), at the
        parameters ``p`` (default ``p0``; for many states also one column per state)."""
        x = np.asarray(x, dtype=float)
        p = self.p0 if p is None else p
        if x.ndim == 1:
            res = self.outputs(x=x, p=p)
            return {k: float(v) for k, v in res.items()}
        p = np.asarray(p, dtype=float)
        call = _outputs_call(self.functions, x.shape[1], p.ndim == 2)
        values = call(x.ravel(order="F"), p.ravel(order="F"))
        return dict(zip(self.output_names, values))

    def derived(self, p=None) -> dict[str, float]:
        """Derived quantities: mean_inertia I0, inertia_variation eps, swept_volume, peak_pressure,
        load_constant beta0, load_linear gamma0, load_quadratic delta0, load_inertia I_L, ..."""
        res = self.functions.derived(p=self.p0 if p is None else p)
        return {k: float(v) for k, v in res.items()}


@lru_cache(maxsize=16)
def _merged_outputs(functions: ModelFunctions) -> ca.Function:
    """The outputs function with its common subexpressions merged (the outputs share most of
    their terms: 0.6-0.7 of the instructions, the same values bit for bit)."""
    x, p = functions.x, functions.p
    fn = functions.outputs
    return ca.Function("merged_outputs", [x, p], fn.call([x, p]), ["x", "p"], list(fn.name_out()), {"cse": True})


_OUTPUT_CALLS = threading.local()  # per thread: the buffers of the mapped outputs


def _outputs_call(functions: ModelFunctions, n: int, per_state: bool) -> BufferedCall:
    """This thread's buffered call of the outputs mapped over n states, with one parameter
    column per state (``per_state``) or one parameter vector for all (made once per size)."""
    calls = getattr(_OUTPUT_CALLS, "cache", None)
    if calls is None:
        calls = _OUTPUT_CALLS.cache = {}
    key = (functions, n, per_state)
    if key not in calls:
        if len(calls) >= 64:
            calls.pop(next(iter(calls)))
        fn = _merged_outputs(functions)
        calls[key] = BufferedCall(fn.map("mapped_outputs", "serial", n, [] if per_state else [1], []))
    return calls[key]


@lru_cache(maxsize=64)
def model_functions(structure: Structure, parameter_names: tuple[str, ...]) -> ModelFunctions:
    """Build (once per structure) the SX graph and its CasADi functions."""
    symbols = {name: ca.SX.sym(name) for name in parameter_names}
    p_vec = ca.vertcat(*symbols.values())
    terms = build_terms(structure, symbols, p_vec)
    builder = rigid if structure.model == "rigid" else flexible
    eq = builder.equations(terms, p_vec)
    to_abs = lambda exprs: ca.substitute(exprs, [eq.internal], [eq.internal_of_absolute])  # noqa: E731
    out_names = list(eq.outputs)
    mass, force, *outs = to_abs([eq.mass, eq.force, *eq.outputs.values()])
    x = ca.vertcat(eq.absolute, eq.v)
    names_in = ["x", "p"]
    derived = {**terms.derived(), **eq.derived}
    return ModelFunctions(
        structure=structure,
        coordinate_names=tuple(eq.coordinate_names),
        velocity_names=tuple(eq.velocity_names),
        parameter_names=parameter_names,
        rhs=ca.Function("rhs", [x, p_vec], [ca.vertcat(eq.v, force / mass)], names_in, ["x_dot"]),
        mass=ca.Function("mass", [x, p_vec], [mass], names_in, ["mass"]),
        force=ca.Function("force", [x, p_vec], [force], names_in, ["force"]),
        outputs=ca.Function("outputs", [x, p_vec], outs, names_in, out_names),
        derived=ca.Function("derived", [p_vec], [ca.SX(v) for v in derived.values()], ["p"], list(derived)),
        internal_accelerations=ca.Function(
            "internal_accelerations", [ca.vertcat(eq.internal, eq.v), p_vec], [eq.force / eq.mass], names_in, ["v_dot"]
        ),
        x=x,
        p=p_vec,
    )


def build_model(config: Config) -> EngineModel:
    """The :class:`EngineModel` of a validated config (symbolic part cached per structure).

    Parameters
    ----------
    config : Config
        A validated config (:func:`enginedyn.load_config`).

    Returns
    -------
    EngineModel
    """
    if not isinstance(config, Config):
        raise ModelError(f"build_model expects a Config (see enginedyn.load_config), got {type(config).__name__}")
    table = parameter_table(config)
    functions = model_functions(structure_of(config), tuple(table))
    return EngineModel(config=config, functions=functions, p0=np.array(list(table.values())))


def model_and_parameters(config: Config | EngineModel,
                         parameters: Mapping[str, float] | None = None) -> tuple[EngineModel, np.ndarray]:
    """The model of an analysis and its parameter vector, as the analyses take them.

    Parameters
    ----------
    config : Config or EngineModel
        A validated config (its model is built) or a built model.
    parameters : dict, optional
        ``{dotted key: value}`` replacing entries of the model's parameter vector (SI; no rebuild).

    Returns
    -------
    model : EngineModel
    p : ndarray
        The parameter vector, ordered as ``model.parameter_names``.
    """
    model = config if isinstance(config, EngineModel) else build_model(config)
    return model, model.parameters(parameters)

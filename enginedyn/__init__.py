"""enginedyn: linear and nonlinear dynamics of reciprocating engines.

Public API::

    config = enginedyn.load_config("configs/four_cylinder_rigid.yaml", {"operating_point.mean_effective_pressure": "6 bar"})
    model = enginedyn.build_model(config)
    orbit = enginedyn.steady_state(config)          # periodic steady state, Floquet multipliers
    result = enginedyn.simulate(config, duration=5.0)
    sens = enginedyn.sensitivity(config)              # d(outputs)/d(every parameter) by AD
    chain = enginedyn.modes(config)                 # natural frequencies of the flexible chain
"""

from .analysis.modes import chain_modes, modes
from .config import Config, json_schema, load_config
from .errors import ConfigError, ConvergenceError, InputError, ModelError, SolverError
from .models import EngineModel, build_model, parameter_table
from .models.linearized import LinearizedModel, linearize
from .results import Branch, ModalResult, PeriodicOrbit, Sensitivities, SimulationResult, SpecialPoint
from .solvers.continuation import continuation
from .solvers.periodic import NoSteadyState, energy_balance_speed, steady_state
from .solvers.sensitivity import sensitivity
from .solvers.simulate import simulate

__all__ = [
    "Branch",
    "ModalResult",
    "SpecialPoint",
    "continuation",
    "Config",
    "ConfigError",
    "ConvergenceError",
    "EngineModel",
    "InputError",
    "LinearizedModel",
    "ModelError",
    "NoSteadyState",
    "PeriodicOrbit",
    "Sensitivities",
    "SimulationResult",
    "SolverError",
    "build_model",
    "chain_modes",
    "energy_balance_speed",
    "json_schema",
    "linearize",
    "load_config",
    "modes",
    "parameter_table",
    "sensitivity",
    "simulate",
    "steady_state",
]

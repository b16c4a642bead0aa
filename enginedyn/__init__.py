"""enginedyn: linear and nonlinear dynamics of reciprocating engines.

Public API::

    config = enginedyn.load_config("configs/four_cylinder_rigid.yaml", {"operating_point.mean_effective_pressure": "6 bar"})
    model = enginedyn.build_model(config)
    orbit = enginedyn.steady_state(config)          # periodic steady state, Floquet multipliers
    soft = enginedyn.load_config("configs/single_cylinder_soft_coupling.yaml")
    branch = enginedyn.continuation(soft, "operating_point.mean_effective_pressure", 6e5, 4e5)  # fold at 5.136 bar
    curve = enginedyn.continue_special_point(soft, branch, 1, "crankshaft.output_stiffness", 500.0, 1500.0)  # its fold curve
    period2 = enginedyn.switch_branch(config, branch, 1)  # the period-2 branch at a period doubling (special point 1)
    result = enginedyn.simulate(config, duration=5.0)
    sens = enginedyn.sensitivity(config)              # d(outputs)/d(every parameter) by AD
    chain = enginedyn.modes(config)                 # natural frequencies of the flexible chain
    estimate = enginedyn.identify_misfire(config, enginedyn.read_trace("trace.csv"))  # misfire levels
    cycles = enginedyn.identify_cycles(config, enginedyn.read_trace("trace.csv"), fit=["load.flywheel_inertia"])  # per cycle
    decoded = enginedyn.decode("daq.csv", wheel="60-2")  # raw crank-sensor recording -> .trace, .diagnostics
    grid = enginedyn.engine_map(config, ["operating_point.mean_effective_pressure=2 bar:8 bar:7"], scheduler="local")
"""

from .analysis.modes import chain_modes, modes
from .config import Config, json_schema, load_config
from .data import bundled_config, bundled_configs
from .errors import ConfigError, ConvergenceError, ConvergenceWarning, InputError, ModelError, SolverError
from .models import EngineModel, build_model, parameter_table
from .models.linearized import LinearizedModel, linearize
from .results import (Branch, CycleEstimate, FoldCurve, MisfireEstimate, ModalResult, PeriodicOrbit, Sensitivities,
                      SimulationResult, SpecialPoint)
from .io.traces import Trace, read_trace
from .scale.engine_map import EngineMap, engine_map
from .solvers.continuation import continuation
from .solvers.branch_switch import switch_branch
from .solvers.fold_curve import continue_special_point
from .solvers.identify import identify_misfire
from .solvers.transient_fit import identify_cycles
from .solvers.periodic import NoSteadyState, energy_balance_speed, steady_state
from .solvers.sensitivity import sensitivity
from .solvers.simulate import simulate
from .sensors.decode import decode

__all__ = [
    "Branch",
    "CycleEstimate",
    "ModalResult",
    "SpecialPoint",
    "Trace",
    "continuation",
    "continue_special_point",
    "switch_branch",
    "FoldCurve",
    "decode",
    "Config",
    "ConfigError",
    "ConvergenceError",
    "ConvergenceWarning",
    "EngineModel",
    "InputError",
    "LinearizedModel",
    "MisfireEstimate",
    "ModelError",
    "NoSteadyState",
    "PeriodicOrbit",
    "Sensitivities",
    "SimulationResult",
    "SolverError",
    "build_model",
    "bundled_config",
    "bundled_configs",
    "chain_modes",
    "energy_balance_speed",
    "engine_map",
    "EngineMap",
    "identify_cycles",
    "identify_misfire",
    "json_schema",
    "linearize",
    "load_config",
    "modes",
    "parameter_table",
    "read_trace",
    "sensitivity",
    "simulate",
    "steady_state",
]

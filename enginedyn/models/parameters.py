"""The model's parameter vector p: every numeric config quantity, named by its dotted key.

Only the structure (model kind, inertia kind, cylinder count, firing angles, which damping and
load forms are used) shapes the symbolic graph; every number is an entry of ``p`` so that
solvers change p_eff, misfire, stiffness, damping or load without rebuilding anything.
"""

from __future__ import annotations

from typing import NamedTuple

from ..config import Config

ENGINE_KEYS = (
    "bore",
    "crank_radius",
    "rod_length",
    "compression_ratio",
    "polytropic_index",
    "ambient_pressure",
    "piston_mass",
    "rod_mass",
    "rod_cg_from_crankpin",
    "rod_inertia_cg",
    "crank_inertia",
    "valvetrain_inertia",
    "cylinder_damping",
)
VEHICLE_KEYS = (
    "mass",
    "wheel_radius",
    "gear_ratio",
    "final_drive",
    "rolling_resistance",
    "grade",
    "drag_coefficient",
    "frontal_area",
    "air_density",
    "gravity",
    "driveline_damping",
    "transmission_inertia",
    "driveshaft_inertia",
    "wheel_inertia",
)
RESISTING_TORQUE_KEYS = ("constant", "linear", "quadratic", "inertia")


class Structure(NamedTuple):
    """Everything about a config that changes the symbolic graph (hashable cache key)."""

    model: str
    inertia: str
    cylinders: int
    firing_angles: tuple[float, ...]
    throw_damping: str  # "throw_damping" | "throw_damping_ratio" | "" (rigid or N = 1)
    throw_damping_reference: str  # stiffness key normalising throw_damping_ratio: "throw_stiffness" | "output_stiffness" | ""
    output_damping: str  # "output_damping" | "output_damping_ratio" | "" (rigid)
    load: str  # "vehicle" | "resisting_torque" | "none"


def structure_of(config: Config) -> Structure:
    """The graph-shaping part of a config."""
    throw = output = reference = ""
    if config.model == "flexible":
        cs = config.crankshaft
        output = "output_damping" if cs.output_damping is not None else "output_damping_ratio"
        if config.cylinders > 1:
            throw = "throw_damping" if cs.throw_damping is not None else "throw_damping_ratio"
            reference = cs.throw_damping_ratio_reference if throw == "throw_damping_ratio" else ""
    if config.load.vehicle is not None:
        load = "vehicle"
    elif config.load.resisting_torque is not None:
        load = "resisting_torque"
    else:
        load = "none"
    return Structure(
        model=config.model,
        inertia=config.inertia,
        cylinders=config.cylinders,
        firing_angles=tuple(float(a) for a in config.firing_angles),
        throw_damping=throw,
        throw_damping_reference=reference,
        output_damping=output,
        load=load,
    )


def parameter_table(config: Config) -> dict[str, float]:
    """Ordered ``{dotted key: SI value}`` of every numeric quantity the model of ``config`` uses.

    Misfire levels are ``operating_point.misfire.1`` .. ``.N`` (cylinder numbers).

    Parameters
    ----------
    config : Config
        A validated config.

    Returns
    -------
    dict
        The model's parameter vector by dotted key, in its order.
    """
    s = structure_of(config)
    table: dict[str, float] = {f"engine.{k}": getattr(config.engine, k) for k in ENGINE_KEYS}
    if s.model == "flexible":
        cs = config.crankshaft
        if s.throw_damping:
            table["crankshaft.throw_stiffness"] = cs.throw_stiffness
            table[f"crankshaft.{s.throw_damping}"] = getattr(cs, s.throw_damping) or 0.0
        table["crankshaft.output_stiffness"] = cs.output_stiffness
        table[f"crankshaft.{s.output_damping}"] = getattr(cs, s.output_damping) or 0.0
    table["load.flywheel_inertia"] = config.load.flywheel_inertia
    table["load.damping"] = config.load.damping
    if s.load == "vehicle":
        table.update({f"load.vehicle.{k}": getattr(config.load.vehicle, k) for k in VEHICLE_KEYS})
    elif s.load == "resisting_torque":
        table.update({f"load.resisting_torque.{k}": getattr(config.load.resisting_torque, k) for k in RESISTING_TORQUE_KEYS})
    table["operating_point.mean_effective_pressure"] = config.operating_point.mean_effective_pressure
    for j, level in enumerate(config.misfire, start=1):
        table[f"operating_point.misfire.{j}"] = level
    if config.sensor is not None:  # the sensor's numbers (the dynamics do not use them; a fit may)
        table["sensor.tdc_offset_deg"] = config.sensor.tdc_offset_deg
        table["sensor.tooth_error_deg"] = config.sensor.tooth_error_deg
    return {k: float(v) for k, v in table.items()}

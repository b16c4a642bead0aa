"""Command line: parse arguments, call the API, write results, map errors to exit codes.

Exit status (docs/usage.md): 0 success; 2 bad input (one line on stderr, no traceback);
3 a solver did not converge (its result is still written, marked so).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import warnings
from pathlib import Path
from typing import Sequence

from .errors import ConfigError, ConvergenceError, InputError, ModelError, SolverError
from .sensors import DEFAULT_NOISE_REL, DEFAULT_TOOTH_ERROR_DEG

EXIT_OK, EXIT_INPUT, EXIT_SOLVER = 0, 2, 3

#: Library arguments as the command line spells them: an error of the library that starts with an
#: argument's name (``jobs: ...``) is reported with its flag (``--jobs: ...``).
FLAGS = {"param": "--param", "start/stop": "--start/--stop", "resume": "--resume", "cycles": "--cycles",
         "noise_rel": "--noise-rel", "tooth_error_deg": "--tooth-error-deg", "wheel": "--teeth", "jobs": "--jobs",
         "override": "--set", "only": "--only", "keys": "--params", "sensitivity_keys": "--sensitivity-params",
         "outputs": "--outputs", "grid": "--grid", "points": "--points", "scheduler": "--scheduler",
         "follow": "--follow", "fit": "--fit"}
FLAGS |= {"wheel": "--wheel", "tdc_offset_deg": "--tdc-offset-deg", "cam_deg": "--cam-deg", "channel": "--channel",
          "time_channel": "--time-channel", "cam_channel": "--cam-channel", "edge": "--edge", "format": "--format",
          "sample_rate": "--sample-rate", "speed_kind": "--speed-kind", "max_repairs": "--max-repairs",
          "raw": "--raw", "history": "--duration", "misfire_schedule": "--misfire-schedule",
          "load_step": "--load-step", "ramp": "--ramp"}  # decode, trace --raw, transients
FLAGS |= {"branch": "--from-branch", "point": "--point", "param2": "--param2", "start2/stop2": "--start2/--stop2"}  # sweep2
FLAGS |= {"fit": "--fit", "load_model": "--load-model"}  # identify


def as_flags(message: str) -> str:
    """A library message with the Python argument it starts with (or that follows a file name
    and a colon) named as the command-line flag."""
    for name, flag in FLAGS.items():
        new, count = re.subn(rf"(^|: ){re.escape(name)}(?=[: ])", lambda m: m.group(1) + flag, message, count=1)
        if count:
            return new
    return message


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        raise InputError(f"{self.prog}: {message}")


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="YAML config file")
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a config entry by dotted key, value read as YAML (repeatable), "
        "e.g. --set operating_point.mean_effective_pressure='6 bar'",
    )


def _add_json_plot(p: argparse.ArgumentParser, json_help: str, plot_help: str) -> None:
    """The ``--json F`` (stored as ``json_out``) and ``--plot F`` options of a command, with their help texts."""
    p.add_argument("--json", dest="json_out", metavar="F", help=json_help)
    p.add_argument("--plot", metavar="F", help=plot_help)


def _quantity_arg(unit: str):
    def parse(text: str) -> float:
        from .units import to_si

        try:
            return to_si(text, unit)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = f"quantity in {unit}"
    return parse


def _add_transient(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """The per-cycle misfire schedule and the load step of a transient (docs/usage.md section 4)."""
    p.add_argument("--misfire-schedule", default=None, metavar="FILE",
                   help=prefix + "misfire levels per engine cycle: a CSV 'cycle,1,2,...' of rows K, A:B or A: and a level "
                   "per cylinder (empty: the config's); unlisted cycles keep the config's levels")
    p.add_argument("--load-step", default=None, metavar="TIME:TORQUE",
                   help=prefix + "from TIME [s] on, the constant load torque beta0 is TORQUE [N m], e.g. 0.5:8 or '0.5 s:8 N*m'")
    p.add_argument("--ramp", action="append", default=[], metavar="KEY=START:STOP:DURATION",
                   help=prefix + "the numeric parameter KEY goes linearly from START to STOP (SI or with units) over the "
                   "first DURATION [s], then stays at STOP (repeatable, one per key), e.g. "
                   "--ramp 'operating_point.mean_effective_pressure=5 bar:8 bar:600'")


def _transient_options(args, config) -> dict:
    """``misfire_schedule``, ``load_step`` and ``ramp`` of :func:`enginedyn.simulate` from the flags."""
    from .solvers.schedule import ParameterRamp

    from .units import to_si

    step = None
    if args.load_step is not None:
        time, sep, torque = args.load_step.partition(":")
        try:
            step = (to_si(time, "s"), to_si(torque, "N*m")) if sep else None
        except ValueError as exc:
            raise InputError(f"--load-step {args.load_step!r}: {exc}") from None
        if step is None:
            raise InputError(f"--load-step {args.load_step!r}: expected TIME:TORQUE, e.g. 0.5:8")
    ramps = [ParameterRamp.parse(text, lambda key, value: _parameter_value(config, key, value, "--ramp", "--ramp"))
             for text in args.ramp]
    return {"misfire_schedule": args.misfire_schedule, "load_step": step, "ramp": ramps or None}


def _add_scheduler(p: argparse.ArgumentParser, default: str | None) -> None:
    """The options of batch work: the execution backend, its workers, resume, progress."""
    p.add_argument("--scheduler", default=default, metavar="none|local|ADDRESS",
                   help="where the work runs: none (this process), local (a Dask LocalCluster of --jobs processes) "
                   "or the address of a Dask scheduler, e.g. tcp://10.0.0.5:8786" +
                   (f" (default {default})" if default else " (default: none for --jobs 1, else local)"))
    p.add_argument("--jobs", type=int, default=None if default else 1, metavar="N",
                   help="worker processes of a local cluster (default: " + ("the CPU count)" if default else "1)"))
    p.add_argument("--resume", action="store_true", help="keep what an interrupted run of the same work wrote")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="enginedyn", description="Linear and nonlinear dynamics of reciprocating engines.")
    parser.add_argument("--version", action="version", version=f"enginedyn {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("validate", help="print the resolved config in SI units")
    _add_common(p)
    p.add_argument("--json", dest="json_out", metavar="F", help="also write the resolved config as JSON")

    sub.add_parser("schema", help="print the JSON Schema of the config file")

    sub.add_parser("configs", help="list the bundled configs, usable by file name in place of CONFIG")

    p = sub.add_parser("simulate", help="transient simulation (CVODES)")
    _add_common(p)
    p.add_argument("--duration", required=True, type=_quantity_arg("s"), metavar="S", help="simulated time [s]")
    p.add_argument("--initial-speed", type=_quantity_arg("rad/s"), default=0.0, metavar="W",
                   help="initial speed of every coordinate [rad/s or e.g. '3000 rpm'] (default: rest)")
    p.add_argument("--initial-angle", type=_quantity_arg("rad"), default=None, metavar="A",
                   help="initial crank angle [rad or e.g. '30 deg'] (default 30 deg after cylinder 1's firing TDC)")
    p.add_argument("--dt", type=_quantity_arg("s"), default=None, metavar="S", help="output sample interval [s] (default 2e-4)")
    p.add_argument("--json", dest="json_out", metavar="F", help="write the summary JSON here")
    p.add_argument("--out", metavar="DIR", help="write histories.csv, histories.npz and summary.json here")
    _add_transient(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("steady", help="periodic steady state (collocation + IPOPT)")
    _add_common(p)
    _add_json_plot(p, "write the result JSON here (waveforms beside it)",
                   "plot speed vs crank angle over 720 deg to this PNG/PDF/SVG")
    p.add_argument("--from", dest="from_result", metavar="RESULT", help="warm start from a previous steady result JSON")
    p.add_argument("--no-fallback", action="store_true",
                   help="when the cold start fails, report it (exit 3) without trying the continuation routes "
                   "and the march of docs/reliability.md")
    p.add_argument("--error-tolerance", type=float, metavar="TOL",
                   help="largest relative discretization error: the intervals are halved or doubled until the "
                   "estimate (the difference to the orbit on twice the intervals) holds (solver.error_tolerance)")
    p.add_argument("--error-estimate", action="store_true",
                   help="report the discretization error of the orbit on the configured mesh (one re-solve on "
                   "twice the intervals)")
    p.add_argument("--fallback-time-limit", type=_quantity_arg("s"), default=None, metavar="S",
                   help="seconds the fallback may take (the config's solver.fallback_time_limit, default 60 s); "
                   "when reached: exit 3 with the best iterate")

    p = sub.add_parser("sweep", help="branch of steady states by pseudo-arclength continuation")
    _add_common(p)
    p.add_argument("--param", metavar="KEY", help="dotted config key, e.g. operating_point.mean_effective_pressure")
    p.add_argument("--start", metavar="A", help="start value (SI, or with units: '1 bar')")
    p.add_argument("--stop", metavar="B", help="stop value (SI, or with units: '10 bar'); with --switch, "
                   "default the end of the branch's range on the side the new branch goes")
    p.add_argument("--from-branch", metavar="F", help="with --switch: the branch JSON of enginedyn sweep (same config)")
    p.add_argument("--switch", type=int, metavar="N", help="switch onto the branch that bifurcates at the N-th of "
                   "--from-branch's special_points, from 1 (a period_doubling: the period-2 branch; a "
                   "branch_point: the other branch)")
    p.add_argument("--max-points", type=int, default=200, metavar="N", help="at most N branch points (default 200)")
    p.add_argument("--ds-max", type=float, default=None, metavar="S",
                   help="largest arclength step, in the scaled metric (parameter range = 1; default 0.1): "
                        "smaller where neighbouring branches lie close")
    p.add_argument("--json", dest="json_out", metavar="F", help="write the branch JSON here (also the checkpoint)")
    p.add_argument("--csv", metavar="F", help="write the branch points as CSV")
    p.add_argument("--plot", metavar="F", help="plot mean speed vs the parameter (stable solid, unstable dashed)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep from its --json checkpoint")
    p.add_argument("--error-tolerance", type=float, metavar="TOL",
                   help="largest relative discretization error of the branch points (solver.error_tolerance): the "
                   "intervals are doubled or halved along the branch, checked at the first point, every 10th, the "
                   "last and every special point")
    p.add_argument("--sensitivity", metavar="OUTPUTS", default=None,
                   help="also store at every point the derivatives of these outputs (comma-separated, e.g. mean_speed) "
                   "w.r.t. --sensitivity-params")
    p.add_argument("--sensitivity-params", metavar="all|KEY,...", default="all", help="parameters of --sensitivity (default all)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("sweep2", help="a fold, period doubling or Neimark-Sacker point of a sweep's branch continued in a second parameter")
    _add_common(p)
    p.add_argument("--from-branch", required=True, metavar="F", help="the branch JSON of enginedyn sweep (same config)")
    p.add_argument("--point", required=True, type=int, metavar="N",
                   help="the fold, period doubling or Neimark-Sacker point: the N-th of the branch's special_points, from 1")
    p.add_argument("--param2", required=True, metavar="KEY", help="dotted config key of the second parameter")
    p.add_argument("--start2", required=True, metavar="A", help="one end of its range (SI, or with units), holding the config's value")
    p.add_argument("--stop2", required=True, metavar="B", help="the end the curve runs towards")
    p.add_argument("--max-points", type=int, default=200, metavar="N", help="at most N curve points (default 200)")
    p.add_argument("--ds-max", type=float, default=None, metavar="S",
                   help="largest arclength step, in the scaled metric (each parameter's range = 1; default 0.1): "
                        "smaller near a narrow cusp")
    p.add_argument("--json", dest="json_out", metavar="F", help="write the fold curve JSON here (also the checkpoint)")
    p.add_argument("--csv", metavar="F", help="write the curve points as CSV")
    p.add_argument("--plot", metavar="F", help="plot the curve in the (param, param2) plane, cusps marked")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep2 from its --json checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("sensitivity", help="derivatives of steady outputs w.r.t. the parameters (AD)")
    _add_common(p)
    p.add_argument("--outputs", default=None, metavar="LIST",
                   help="comma-separated outputs: mean_speed, period, speed_min, speed_max, cyclic_irregularity, "
                   "twist_max (default mean_speed,cyclic_irregularity and twist_max (flexible) or speed_min (rigid))")
    p.add_argument("--params", default="all", metavar="all|KEY,...", help="parameters by dotted config key (default all)")
    p.add_argument("--top", type=int, default=10, metavar="N", help="rows per output in the printed ranking (default 10)")
    _add_json_plot(p, "write values, derivatives and elasticities as JSON",
                   "tornado plot of the elasticities to this PNG/PDF/SVG")
    p = sub.add_parser("trace", help="synthetic measured crank-speed trace of the steady state or of a transient "
                       "(crank-wheel sensor)")
    _add_common(p)
    p.add_argument("--out", required=True, metavar="F", help="trace file to write: CSV, or MDF4 for .mf4")
    p.add_argument("--cycles", type=int, default=None, metavar="N", help="engine cycles of the steady state (default 4)")
    p.add_argument("--noise-rel", type=float, default=DEFAULT_NOISE_REL, metavar="R",
                   help=f"relative white speed noise (default {DEFAULT_NOISE_REL:g})")
    p.add_argument("--teeth", "--wheel", dest="teeth", default=None, metavar="N-M",
                   help="crank wheel: positions-missing such as 60-2, 36-2-1, or tooth angles (default sensor.wheel, 60-2)")
    p.add_argument("--tooth-error-deg", type=float, default=None, metavar="E",
                   help="standard deviation of the tooth edge positions [deg] "
                   f"(default sensor.tooth_error_deg, {DEFAULT_TOOTH_ERROR_DEG:g})")
    p.add_argument("--seed", type=int, default=None, metavar="S", help="random seed (default: fresh)")
    p.add_argument("--raw", choices=("analog", "hall", "edges"), default=None,
                   help="write what a sensor and DAQ record instead of the trace: VR voltage (analog), Hall voltage, "
                   "or a logic analyser's edge log (docs/decode.md)")
    p.add_argument("--sample-rate", type=float, default=None, metavar="HZ",
                   help="--raw: DAQ sample rate, or the edge log's timer rate [Hz] (default 50 kHz analog, 1 MHz edges)")
    p.add_argument("--tdc-offset-deg", type=float, default=None, metavar="A",
                   help="--raw: crank angle of cylinder 1's firing TDC after tooth 0 [deg] (default sensor.tdc_offset_deg, 0)")
    p.add_argument("--cam-deg", type=float, default=None, metavar="C",
                   help="--raw: add a cam channel rising at this angle of the 720 deg cycle [deg]")
    p.add_argument("--duration", type=_quantity_arg("s"), default=None, metavar="S",
                   help="a transient of this length from --initial-speed (simulate) instead of the steady state")
    p.add_argument("--initial-speed", type=_quantity_arg("rad/s"), default=None, metavar="W",
                   help="with --duration: initial speed [rad/s or e.g. '300 rpm'] (default: rest)")
    _add_transient(p, "with --duration: ")

    p = sub.add_parser("identify", help="misfire levels and load torque from a speed trace (least squares)")
    _add_common(p)
    p.add_argument("trace", help="trace file (CSV or MDF4), or a directory of them (batch)")
    _add_json_plot(p, "write the result JSON here (one trace)",
                   "measured vs fitted speed and the levels, to this PNG/PDF/SVG (one trace)")
    p.add_argument("--tooth-error-deg", type=float, default=None, metavar="E",
                   help="standard deviation of the crank wheel's edge positions [deg], 0 for an ideal encoder "
                        f"(default sensor.tooth_error_deg, {DEFAULT_TOOTH_ERROR_DEG:g})")
    p.add_argument("--speed-kind", choices=("mean", "instantaneous"), default=None,
                   help="what the trace's speeds are: the mean since the previous row, or instantaneous samples "
                   "(default: as the trace declares, else mean)")
    p.add_argument("--per-cycle", action="store_true",
                   help="fit the transient motion over the whole trace: the indicated work of every cylinder in every "
                   "cycle and the load torque (docs/identification.md)")
    p.add_argument("--fit", action="append", default=[], metavar="KEY[=START]",
                   help="also estimate this numeric config key (dotted, e.g. load.flywheel_inertia, or the wheel's "
                   "sensor.tdc_offset_deg), starting at the config's value or START; repeatable; the result's fitted "
                   "holds value and 95 %% interval")
    p.add_argument("--load-model", choices=("constant", "step"), default="constant",
                   help="--per-cycle: one load torque over the trace, or one that steps once at a fitted time by a "
                   "fitted amount (the result's load_step; default constant)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="batch: worker processes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="none|local|ADDRESS",
                   help="batch: where the fits run: none (this process), local (a Dask LocalCluster of --jobs "
                   "processes) or a Dask scheduler address (default: none for --jobs 1, else local)")
    p.add_argument("--out", metavar="DIR", help="batch: result directory (default TRACE_DIR/identified)")
    p.add_argument("--resume", action="store_true", help="batch: keep the results of an interrupted run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("decode", help="decode a raw crank-sensor recording (voltage, edge log, edge times) into a speed trace")
    p.add_argument("raw", help="recording: delimited text or MDF4 (docs/decode.md)")
    p.add_argument("--out", required=True, metavar="F", help="trace file to write: CSV, or MDF4 for .mf4")
    p.add_argument("--wheel", default=None, metavar="N-M|auto",
                   help="crank wheel: 60-2, 36-1, 36-2-1, tooth angles '0,6,...', or auto (default sensor.wheel, 60-2)")
    p.add_argument("--format", dest="fmt", choices=("analog", "edges", "times"), default=None,
                   help="force the kind of recording (default: detected from the content)")
    p.add_argument("--channel", default=None, metavar="N|NAME", help="crank channel: column number (from 1) or header name "
                   "(default: the first column after the time column)")
    p.add_argument("--time-channel", default=None, metavar="N|NAME", help="time column [s] (default: the first)")
    p.add_argument("--edge", choices=("rising", "falling"), default="rising",
                   help="crossing that marks a tooth (default rising; a VR signal: the one at the tooth centre)")
    p.add_argument("--tdc-offset-deg", type=float, default=None, metavar="A",
                   help="crank angle of cylinder 1's firing TDC after the first edge following the gap [deg] "
                   "(default sensor.tdc_offset_deg, 0)")
    p.add_argument("--cam-channel", default=None, metavar="N|NAME", help="cam channel: resolves the phase of the cycle")
    p.add_argument("--cam-deg", type=float, default=None, metavar="C",
                   help="angle of the 720 deg cycle, from cylinder 1's firing TDC, at which the cam signal rises [deg] "
                   "(default: somewhere in 0-360)")
    p.add_argument("--max-repairs", type=int, default=2, metavar="N",
                   help="a revolution with more inserted or removed edges is dropped (default 2)")
    p.add_argument("--json", dest="json_out", metavar="F", help="write the diagnostics JSON here")
    p.add_argument("--plot", metavar="F", help="speed vs time with the repaired places marked, to this PNG/PDF/SVG")
    p.add_argument("--config", default=None, metavar="CONFIG", help="read the sensor section of this config")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config entry (with --config), e.g. --set sensor.wheel=36-1")

    p = sub.add_parser("map", help="steady states over a grid of operating points and design parameters (Dask)")
    _add_common(p)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:N",
                   help="a grid axis, N values from START to STOP (units allowed; repeatable; the last varies fastest)")
    p.add_argument("--points", metavar="FILE", help="instead of --grid: a CSV of points whose header names the keys")
    p.add_argument("--outputs", default=None, metavar="LIST",
                   help="comma-separated columns: mean_speed, mean_speed_rpm, period, speed_min, speed_max, "
                   "cyclic_irregularity, twist_max, stable, max_multiplier, floquet_margin, misfire_sensitivity, "
                   "d(OUTPUT)/d(KEY) for any differentiable output and numeric key (default mean_speed,cyclic_irregularity,twist_max,stable,floquet_margin)")
    p.add_argument("--out", required=True, metavar="F", help="the table: Parquet, or CSV for .csv (parts in F.parts/)")
    p.add_argument("--plot", metavar="F", help="heat map of --plot-output over the two fastest axes, stability boundary drawn")
    p.add_argument("--plot-output", default=None, metavar="NAME", help="the output of --plot (default the first of --outputs)")
    p.add_argument("--follow", choices=("auto", "always", "never"), default="auto",
                   help="continue the rows along the fastest axis: where a warm-started march jumps (auto, default), "
                   "always, or never")
    _add_scheduler(p, default="local")

    p = sub.add_parser("modes", help="natural frequencies and mode shapes of the flexible chain (mean inertias)")
    _add_common(p)
    _add_json_plot(p, "write the result JSON here", "Campbell diagram (orders 0.5-12) to this PNG/PDF/SVG")
    p.add_argument("--max-speed", type=_quantity_arg("rad/s"), default=None, metavar="W",
                   help="speed range of the Campbell plot [rad/s or e.g. '6000 rpm'] (default 8000 rpm)")

    p = sub.add_parser("figures", help="the paper's Figs. 3-12 as PNG + CSV (and figures.json with the measured numbers)")
    p.add_argument("--out", default="figures", metavar="DIR", help="output directory (default ./figures)")
    p.add_argument("--only", default=None, metavar="NAMES", help="comma-separated figures, e.g. fig3,fig8a (default all)")
    p.add_argument("--fast", action="store_true", help="coarse mesh and few points: seconds per figure (for tests)")
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("enginedyn")
    except PackageNotFoundError:
        return "unknown"


def _load(args):
    from .config import load_config

    return load_config(args.config, args.overrides)


def _cmd_validate(args) -> int:
    import yaml

    from .io.files import write_json

    config = _load(args)
    resolved = config.to_dict()
    sys.stdout.write(f"# {args.config}: valid; resolved config in SI units\n")
    sys.stdout.write(yaml.safe_dump(resolved, sort_keys=False, default_flow_style=None))
    if args.json_out:
        write_json(args.json_out, resolved)
    return EXIT_OK


def _cmd_schema(args) -> int:
    from .config import json_schema

    sys.stdout.write(json.dumps(json_schema(), indent=2) + "\n")
    return EXIT_OK


def _cmd_configs(args) -> int:
    from .config import parse_yaml
    from .data import bundled_config, bundled_configs

    names = bundled_configs()
    width = max((len(name) for name in names), default=0)
    titles = [parse_yaml(bundled_config(name).read_text(encoding="utf-8"), source=name).get("name", "") for name in names]
    sys.stdout.write("".join(f"{name:<{width}}  {title}\n" for name, title in zip(names, titles)))
    return EXIT_OK


def _cmd_simulate(args) -> int:
    from .io.files import to_jsonable
    from .solvers.simulate import DEFAULT_DT, DEFAULT_INITIAL_ANGLE, simulate

    config = _load(args)
    kwargs = dict(
        initial_speed=args.initial_speed,
        initial_angle=DEFAULT_INITIAL_ANGLE if args.initial_angle is None else args.initial_angle,
        dt=DEFAULT_DT if args.dt is None else args.dt,
        progress=False if args.no_progress else None,
    )
    code = EXIT_OK
    try:
        result = simulate(config, args.duration, **kwargs, **_transient_options(args, config))
    except ConvergenceError as exc:
        result, code = exc.result, EXIT_SOLVER
        print(f"enginedyn simulate: {exc}", file=sys.stderr)
    summary = result.summary()
    if args.out or args.json_out:
        directory = Path(args.out) if args.out else Path(args.json_out).with_suffix("").with_name(Path(args.json_out).stem + "_histories")
        written = json.loads(result.save(directory, json_path=args.json_out).read_text())["histories"]
        summary["histories"] = {"csv": written["csv"], "npz": written["npz"]}
    if summary.get("stalled"):
        print(f"enginedyn simulate: warning: {summary['message']}", file=sys.stderr)
    sys.stdout.write(json.dumps(to_jsonable(summary), indent=2) + "\n")
    return code


def _cmd_steady(args) -> int:
    from .io.files import to_jsonable, write_json
    from .results import PeriodicOrbit
    from .solvers.periodic import NoSteadyState, steady_state

    config = _load(args)
    if args.fallback_time_limit is not None:
        try:
            config = config.with_overrides({"solver.fallback_time_limit": args.fallback_time_limit})
        except ConfigError as exc:
            raise InputError(f"--fallback-time-limit: {exc}") from None
    guess = None
    if args.from_result:
        try:
            guess = PeriodicOrbit.load(args.from_result)
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"--from {args.from_result}: not a steady-state result ({exc.__class__.__name__}: {exc})") from None
    code = EXIT_OK
    try:
        orbit = steady_state(config, guess=guess, fallback=not args.no_fallback, error_tolerance=args.error_tolerance,
                             estimate_error=args.error_estimate)
    except NoSteadyState as exc:
        print(f"enginedyn steady: {exc}", file=sys.stderr)
        summary = {"converged": False, "message": str(exc), "minimum_mean_effective_pressure": exc.minimum_p_eff}
        if args.json_out:
            write_json(args.json_out, summary)
        sys.stdout.write(json.dumps(to_jsonable(summary), indent=2) + "\n")
        return EXIT_SOLVER
    except ConvergenceError as exc:
        orbit, code = exc.result, EXIT_SOLVER
        print(f"enginedyn steady: {exc}; the unconverged result is marked converged: false", file=sys.stderr)
    summary = orbit.summary()
    if args.json_out:
        summary["waveforms"] = json.loads(orbit.save(args.json_out).read_text())["waveforms"]
    if args.plot:
        from .plotting import plot_steady_state

        plot_steady_state(orbit, path=args.plot)
    sys.stdout.write(json.dumps(to_jsonable(summary), indent=2) + "\n")
    return code


def _parameter_value(config, key: str, text: str, flag: str, key_flag: str = "--param") -> float:
    """A value for ``key`` (given by ``key_flag``) on the command line (number or quantity with
    units), in SI."""
    from .models import parameter_table

    table = parameter_table(config)
    if key not in table:
        raise InputError(f"{key_flag} {key}: not a numeric parameter of this config; one of: {', '.join(table)}")
    try:
        return parameter_table(config.with_overrides({key: text}))[key]
    except ConfigError as exc:
        raise InputError(f"{flag} {text!r}: {exc}") from None


def _cmd_sweep(args) -> int:
    from .io.files import to_jsonable
    from .solvers.continuation import continuation

    config = _load(args)
    if args.max_points < 2:
        raise InputError(f"--max-points: need at least 2, got {args.max_points}")
    _check_ds_max(args.ds_max)
    if args.resume and not args.json_out:
        raise InputError("--resume needs --json F, the checkpoint of the interrupted sweep")
    if args.switch is not None or args.from_branch is not None:
        branch = _switched(config, args)
    else:
        missing = [flag for flag, value in (("--param", args.param), ("--start", args.start), ("--stop", args.stop))
                   if value is None]
        if missing:
            raise InputError(f"{', '.join(missing)}: required (or --from-branch F --switch N)")
        start = _parameter_value(config, args.param, args.start, "--start")
        stop = _parameter_value(config, args.param, args.stop, "--stop")
        branch = continuation(config, args.param, start, stop, max_points=args.max_points, ds_max=args.ds_max,
                              checkpoint=args.json_out,
                              resume=args.resume, progress=False if args.no_progress else None,
                              sensitivity_outputs=args.sensitivity, sensitivity_keys=args.sensitivity_params,
                              error_tolerance=args.error_tolerance, on_failure="ignore")
    # exit 3 without a branch, when its last point failed its self-check (the warning says why),
    # or when its corrector failed before the stop
    code = EXIT_OK if branch.points and branch.points[-1].get("converged", True) else EXIT_SOLVER
    if not branch.points or _corrector_failed(branch.end):
        code = EXIT_SOLVER
        print(f"enginedyn sweep: {branch.end}", file=sys.stderr)
    if args.json_out or args.csv:
        branch.save(args.json_out or Path(args.csv).with_suffix(".json"), args.csv)
    if args.plot and branch.points:
        from .plotting import plot_branch

        plot_branch(branch, path=args.plot)
    summary = branch.summary()
    sys.stdout.write(json.dumps(to_jsonable({k: v for k, v in summary.items() if k != "points"} |
                                            {"n_points": len(branch.points)}), indent=2) + "\n")
    return code


def _switched(config, args):
    """The branch of ``sweep --from-branch F --switch N``."""
    from .solvers.branch_switch import switch_branch
    from .solvers.fold_curve import load_branch

    if args.switch is None or args.from_branch is None:
        raise InputError("--from-branch and --switch: each needs the other")
    if args.param is not None or args.start is not None:
        raise InputError("--param/--start: not with --switch (the branch's parameter, from its special point)")
    if args.sensitivity:
        raise InputError("--sensitivity: not with --switch")
    branch = load_branch(args.from_branch)
    stop = None if args.stop is None else _parameter_value(config, branch.parameter, args.stop, "--stop")
    try:
        return switch_branch(config, branch, args.switch, stop=stop, max_points=args.max_points, ds_max=args.ds_max,
                             checkpoint=args.json_out, resume=args.resume, progress=False if args.no_progress else None,
                             error_tolerance=args.error_tolerance, on_failure="ignore")
    except InputError as exc:  # the special point is --switch here, not --point
        raise InputError(re.sub(r"^point ", "--switch ", str(exc))) from None


def _check_ds_max(ds_max: float | None) -> None:
    """``--ds-max`` lies in (0, 1] (the scaled metric: a parameter's range is 1)."""
    if ds_max is not None and not (0 < ds_max <= 1):
        raise InputError(f"--ds-max: need a step in (0, 1], got {ds_max:g}")


def _corrector_failed(end: str | None) -> bool:
    """Whether a branch or curve ended because its corrector failed (exit status 3)."""
    return bool(end) and end.startswith("corrector failed")


def _cmd_sweep2(args) -> int:
    from .io.files import to_jsonable
    from .solvers.fold_curve import continue_special_point

    config = _load(args)
    start2 = _parameter_value(config, args.param2, args.start2, "--start2", "--param2")
    stop2 = _parameter_value(config, args.param2, args.stop2, "--stop2", "--param2")
    if args.max_points < 2:
        raise InputError(f"--max-points: need at least 2, got {args.max_points}")
    if args.resume and not args.json_out:
        raise InputError("--resume needs --json F, the checkpoint of the interrupted sweep2")
    _check_ds_max(args.ds_max)
    curve = continue_special_point(config, args.from_branch, args.point, args.param2, start2, stop2,
                                   max_points=args.max_points, ds_max=args.ds_max, checkpoint=args.json_out,
                                   resume=args.resume,
                                   progress=False if args.no_progress else None, on_failure="ignore")
    code = EXIT_OK if curve.points and not _corrector_failed(curve.end) else EXIT_SOLVER
    if code == EXIT_SOLVER:
        print(f"enginedyn sweep2: {curve.end}", file=sys.stderr)
    if args.json_out or args.csv:
        curve.save(args.json_out or Path(args.csv).with_suffix(".json"), args.csv)
    if args.plot and curve.points:
        from .plotting import plot_fold_curve

        plot_fold_curve(curve, path=args.plot)
    summary = curve.summary()
    sys.stdout.write(json.dumps(to_jsonable({k: v for k, v in summary.items() if k != "points"} |
                                            {"n_points": len(curve.points)}), indent=2) + "\n")
    return code


def _cmd_sensitivity(args) -> int:
    from .solvers.sensitivity import sensitivity

    config = _load(args)
    if args.top < 1:
        raise InputError(f"--top: need at least 1, got {args.top}")
    code = EXIT_OK
    try:
        result = sensitivity(config, outputs=args.outputs, keys=args.params)
    except ConvergenceError as exc:
        if exc.result is None:
            raise
        result, code = exc.result, EXIT_SOLVER
        print(f"enginedyn sensitivity: {exc}; values written, no derivatives", file=sys.stderr)
    if args.json_out:
        result.save(args.json_out)
    if args.plot and result.converged:
        from .plotting import plot_tornado

        plot_tornado(result, path=args.plot)
    sys.stdout.write(_ranking_table(result, args.top))
    return code


def _ranking_table(result, top: int) -> str:
    """The parameters ranked by |elasticity| for every output, as text."""
    lines = [f"# {result.config_name}: steady solve {result.steady_time:.3f} s, "
             f"all derivatives {result.derivative_time:.3f} s"]
    for name, value in result.values.items():
        lines.append(f"\n{name} = {value:.10g}")
        rows = result.ranked(name)
        if not rows:
            continue
        lines.append(f"  {'rank':>4}  {'parameter':<42} {'value':>12} {'elasticity':>12} {'derivative':>14}")
        for i, (key, elasticity, derivative) in enumerate(rows[:top], 1):
            mark = " *" if key in result.left_derivatives.get(name, {}) else ""
            elast = f"{elasticity:+12.4g}" if elasticity is not None else f"{'-':>12}"
            lines.append(f"  {i:>4}  {key:<42} {result.parameters[key]:>12.5g} {elast} {derivative:>+14.6g}{mark}")
        if len(rows) > top:
            lines.append(f"  ... {len(rows) - top} more (--top, --json)")
    if any(result.left_derivatives.values()):
        lines.append("\n* one-sided: the derivative for an increase; a decrease differs (equal peaks that the parameter "
                     "separates, see left_derivatives in --json)")
    return "\n".join(lines) + "\n"


def _cmd_modes(args) -> int:
    from .analysis.modes import modes
    from .io.files import to_jsonable

    config = _load(args)
    if args.max_speed is not None and not args.max_speed > 0:
        raise InputError(f"--max-speed: must be > 0, got {args.max_speed:g} rad/s")
    result = modes(config)
    if args.json_out:
        result.save(args.json_out)
    if args.plot:
        from .plotting import plot_campbell

        rpm = {} if args.max_speed is None else {"max_speed_rpm": args.max_speed * 30.0 / math.pi}
        plot_campbell(result, path=args.plot, **rpm)
    summary = result.summary()
    summary["campbell"] = {"orders": summary["campbell"]["orders"], "n_crossings": len(summary["campbell"]["crossings"])}
    sys.stdout.write(json.dumps(to_jsonable(summary), indent=2) + "\n")  # crossings only in --json F
    return EXIT_OK


def _sensor_setting(config, flag_value, key: str, default):
    """A sensor setting: the flag, else the config's sensor section, else the default."""
    if flag_value is not None:
        return flag_value
    sensor = getattr(config, "sensor", None) if config is not None else None
    return getattr(sensor, key) if sensor is not None else default


def _cmd_trace(args) -> int:
    from .io.traces import write_trace
    from .sensors import CrankWheel, synthetic_trace
    from .solvers.periodic import steady_state

    config = _load(args)
    wheel = CrankWheel.parse(_sensor_setting(config, args.teeth, "wheel", "60-2"))
    tooth_error_deg = _sensor_setting(config, args.tooth_error_deg, "tooth_error_deg", DEFAULT_TOOTH_ERROR_DEG)
    if args.duration is None:
        if args.misfire_schedule is not None or args.load_step is not None or args.ramp:
            raise InputError("--misfire-schedule, --load-step and --ramp need --duration (a transient)")
        if args.initial_speed is not None:
            raise InputError("--initial-speed needs --duration (a transient); without it the steady state is recorded")
    elif args.cycles is not None:
        raise InputError("--cycles is for the steady state; a transient lasts --duration")
    if args.raw:
        return _trace_raw(args, config, wheel, tooth_error_deg)
    if args.duration is not None:
        return _trace_transient(args, config, wheel, tooth_error_deg)
    from .models import build_model

    model = build_model(config)
    orbit = steady_state(model)
    cycles = 4 if args.cycles is None else args.cycles
    columns = synthetic_trace(orbit, cycles=cycles, wheel=wheel, noise_rel=args.noise_rel,
                              tooth_error_deg=tooth_error_deg, seed=args.seed,
                              location=_sensor_setting(config, None, "location", "flywheel"))
    path = write_trace(args.out, {k: columns[k] for k in ("crank_angle_deg", "speed_rad_s", "time_s")})
    sys.stdout.write(json.dumps({"trace": str(path), "rows": int(columns["speed_rad_s"].size), "cycles": cycles,
                                 "mean_speed": orbit.mean_speed, "misfire": _misfire_levels(model),
                                 "load_torque": model.derived()["load_constant"]}, indent=2) + "\n")
    return EXIT_OK


def _trace_transient(args, config, wheel, tooth_error_deg: float) -> int:
    """``trace --duration``: the trace of a simulated transient (a stall ends it)."""
    from .io.files import to_jsonable
    from .io.traces import write_trace
    from .sensors import transient_trace
    from .solvers.simulate import simulate

    history = simulate(config, args.duration, initial_speed=args.initial_speed or 0.0, dt=1e-4, progress=False,
                       **_transient_options(args, config))
    columns = transient_trace(history, wheel=wheel, noise_rel=args.noise_rel, tooth_error_deg=tooth_error_deg,
                              seed=args.seed, location=_sensor_setting(config, None, "location", "flywheel"))
    path = write_trace(args.out, {k: columns[k] for k in ("crank_angle_deg", "speed_rad_s", "time_s")})
    angle, time = columns["crank_angle_deg"], columns["time_s"]
    info = history.summary()
    out = {"trace": str(path), "rows": int(angle.size), "crank_angle_deg": [float(angle[0]), float(angle[-1])],
           "time_s": [float(time[0]), float(time[-1])], "stalled": columns["stalled"],
           **{k: info[k] for k in ("misfire_schedule", "load_step", "ramp") if k in info}}
    if columns["stalled"]:
        print(f"enginedyn trace: warning: {info['message'] or 'the engine stopped'}; the trace ends at "
              f"{angle[-1]:.1f} deg", file=sys.stderr)
    sys.stdout.write(json.dumps(to_jsonable(out), indent=2) + "\n")
    return EXIT_OK


def _trace_raw(args, config, wheel, tooth_error_deg: float) -> int:
    """``trace --raw``: a synthetic recording of the steady state or of a transient."""
    import numpy as np

    from .io.files import to_jsonable
    from .sensors.synthetic import Motion, raw_recording, write_raw

    rate = args.sample_rate or (1e6 if args.raw == "edges" else 50e3)
    tdc = _sensor_setting(config, args.tdc_offset_deg, "tdc_offset_deg", 0.0)
    rng = np.random.default_rng(args.seed)
    tooth_errors = tooth_error_deg * rng.standard_normal(wheel.teeth)  # drawn as the trace command draws them
    if args.duration is not None:
        from .solvers.simulate import simulate

        history = simulate(config, args.duration, initial_speed=args.initial_speed or 0.0, dt=1e-4, progress=False,
                           **_transient_options(args, config))
        motion = Motion.history(history, location=_sensor_setting(config, None, "location", "flywheel"))
        if history.summary()["stalled"]:
            print(f"enginedyn trace: warning: {history.summary()['message']}; the recording ends at "
                  f"{motion.angle_deg[-1]:.1f} deg", file=sys.stderr)
    else:
        from .models import build_model
        from .solvers.periodic import steady_state

        # from 90 deg before tooth 0 of the first cycle to the same place after the last
        start = -tdc - 90.0
        motion = Motion.steady(steady_state(build_model(config)), (4 if args.cycles is None else args.cycles) + 0.25,
                               start_deg=start, location=_sensor_setting(config, None, "location", "flywheel"))
    rec = raw_recording(motion, wheel, args.raw, sample_rate=rate, tdc_offset_deg=tdc, tooth_errors_deg=tooth_errors,
                        cam_deg=args.cam_deg, seed=None if args.seed is None else args.seed + 1)
    path = write_raw(args.out, rec["columns"])
    sys.stdout.write(json.dumps(to_jsonable({
        "raw": str(path), "kind": args.raw, "rows": int(next(iter(rec["columns"].values())).size),
        "columns": list(rec["columns"]), "sample_rate_hz": rate, "wheel": wheel.name, "edges": int(rec["edge_times"].size),
        "duration_s": float(motion.time[-1] - motion.time[0]), "tdc_offset_deg": tdc}), indent=2) + "\n")
    return EXIT_OK


def _cmd_decode(args) -> int:
    from .io.files import to_jsonable, write_json
    from .sensors.decode import decode, plot_decoded

    config = None
    if args.config:
        from .config import load_config

        config = load_config(args.config, args.overrides)
    elif args.overrides:
        raise InputError("--set needs --config")
    result = decode(args.raw, _sensor_setting(config, args.wheel, "wheel", "60-2"), fmt=args.fmt, channel=args.channel,
                    time_channel=args.time_channel, edge=args.edge,
                    tdc_offset_deg=_sensor_setting(config, args.tdc_offset_deg, "tdc_offset_deg", 0.0),
                    cam_channel=args.cam_channel, cam_deg=args.cam_deg, max_repairs=args.max_repairs)
    path = result.save(args.out)
    if args.json_out:
        write_json(args.json_out, result.diagnostics)
    if args.plot:
        plot_decoded(result, path=args.plot)
    d = result.diagnostics
    brief = {"trace": str(path), **{k: d[k] for k in ("format", "wheel", "wheel_detected", "revolutions", "edges",
                                                      "rejected", "inserted", "mean_speed", "rows", "phase_known",
                                                      "speed_mean_rad_s", "speed_min_rad_s", "speed_max_rad_s")},
             **{k: d[k]["count"] for k in ("edges_rejected", "edges_removed", "edges_inserted")},
             "revolutions_dropped": len(d["revolutions_dropped"])}
    sys.stdout.write(json.dumps(to_jsonable(brief), indent=2) + "\n")
    return EXIT_OK


def _misfire_levels(model) -> list[float]:
    return [float(model.p0[model.parameter_index(f"operating_point.misfire.{j + 1}")]) for j in range(model.cylinders)]


def _cmd_identify(args) -> int:
    from .io.files import to_jsonable

    config = _load(args)
    if args.load_model != "constant" and not args.per_cycle:
        raise InputError("--load-model: the steady fit has one load torque; a load step needs --per-cycle")
    if Path(args.trace).is_dir():
        return _identify_batch(config, args)
    if args.jobs != 1 or args.out or args.resume or args.scheduler:
        raise InputError("--jobs, --scheduler, --out and --resume are for a directory of traces")
    from .io.traces import read_trace
    from .solvers.identify import identify_misfire

    trace = read_trace(args.trace, speed_kind=args.speed_kind)
    tooth_error_deg = _sensor_setting(config, args.tooth_error_deg, "tooth_error_deg", DEFAULT_TOOTH_ERROR_DEG)
    from .models import build_model

    model = build_model(config)
    if args.per_cycle:
        from .plotting import plot_cycles as plot
        from .solvers.transient_fit import identify_cycles

        def fit():
            return identify_cycles(model, trace, fit=args.fit, tooth_error_deg=tooth_error_deg, load_model=args.load_model)
    else:
        from .plotting import plot_identification as plot

        def fit():
            return identify_misfire(model, trace, tooth_error_deg=tooth_error_deg, fit=args.fit)
    code = EXIT_OK
    try:
        result = fit()
    except ConvergenceError as exc:
        if exc.result is None:
            raise
        result, code = exc.result, EXIT_SOLVER
        print(f"enginedyn identify: {exc}; the result is marked converged: false", file=sys.stderr)
    for warning in result.warnings:
        print(f"enginedyn identify: warning: {warning}", file=sys.stderr)
    if args.json_out:
        result.save(args.json_out)
    if args.plot:
        plot(result, path=args.plot)
    summary = result.summary()
    if args.per_cycle:  # the cycles are in --json F; the terminal gets their count and the misfires
        summary["cycles"] = len(summary["cycles"])
        summary["misfires"] = [{"cycle": c, "cylinder": j} for c, j in result.misfires()]
    else:
        summary.pop("covariance")
    sys.stdout.write(json.dumps(to_jsonable(summary), indent=2) + "\n")
    return code


def _identify_batch(config, args) -> int:
    from .batch import identify_batch

    if args.json_out or args.plot:
        raise InputError("--json and --plot are for one trace; a batch writes one JSON per trace into --out")
    if args.speed_kind is not None:
        raise InputError("--speed-kind is for one trace; a batch reads what each trace declares")
    report = identify_batch(config, args.trace, out=args.out, jobs=args.jobs, resume=args.resume, scheduler=args.scheduler,
                            tooth_error_deg=_sensor_setting(config, args.tooth_error_deg, "tooth_error_deg",
                                                            DEFAULT_TOOTH_ERROR_DEG),
                            progress=False if args.no_progress else None, per_cycle=args.per_cycle, fit=args.fit,
                            load_model=args.load_model)
    sys.stdout.write(json.dumps(report.summary(), indent=2) + "\n")
    if report.failed:
        print(f"enginedyn identify: {report.failed} fit(s) failed; see {report.summary_csv}", file=sys.stderr)
        return EXIT_SOLVER
    if report.bad_input:
        print(f"enginedyn identify: {report.bad_input} bad trace(s); see {report.summary_csv}", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK


def _cmd_map(args) -> int:
    from .io.files import to_jsonable
    from .scale.engine_map import engine_map

    config = _load(args)
    if bool(args.grid) == bool(args.points):
        raise InputError("--grid or --points: give grid axes (--grid KEY=START:STOP:N) or a --points file, not both")
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    result = engine_map(config, args.grid or None, points=args.points, outputs=args.outputs, out=args.out,
                        scheduler=args.scheduler, jobs=jobs, resume=args.resume, follow=args.follow,
                        progress=False if args.no_progress else None)
    if args.plot:
        from .plotting import plot_map

        if not result.axes:
            raise InputError("--plot: a heat map needs --grid axes, not --points")
        output = args.plot_output or result.outputs[0]
        if output not in result.outputs:
            raise InputError(f"--plot-output {output!r}: not one of the --outputs ({', '.join(result.outputs)})")
        plot_map(result, output, path=args.plot)
    summary = result.summary()
    sys.stdout.write(json.dumps(to_jsonable({**summary, "table": args.out}), indent=2) + "\n")
    if summary["failed_points"]:
        print(f"enginedyn map: {summary['failed_points']} point(s) failed; see the status and message columns of "
              f"{args.out}", file=sys.stderr)
        return EXIT_SOLVER
    return EXIT_OK


def _cmd_figures(args) -> int:
    from .figures import make_figures

    make_figures(args.out, args.only, fast=args.fast)
    return EXIT_OK


_COMMANDS = {"validate": _cmd_validate, "schema": _cmd_schema, "configs": _cmd_configs, "simulate": _cmd_simulate, "steady": _cmd_steady,
             "sweep": _cmd_sweep, "sweep2": _cmd_sweep2, "sensitivity": _cmd_sensitivity, "modes": _cmd_modes, "trace": _cmd_trace,
             "identify": _cmd_identify, "figures": _cmd_figures, "decode": _cmd_decode, "map": _cmd_map}


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one stderr line (no source line)."""
    print(f"enginedyn: warning: {as_flags(str(message))}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``enginedyn`` console script; returns the exit status.

    Plots go to files: matplotlib's Agg backend, unless ``MPLBACKEND`` names another (set here,
    before matplotlib is imported; a process that has imported it keeps its backend).
    """
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        args = build_parser().parse_args(argv)
        with warnings.catch_warnings():
            warnings.showwarning = _warning_line
            return _COMMANDS[args.command](args)
    except (ConfigError, InputError, ModelError) as exc:
        print(f"enginedyn: error: {as_flags(str(exc))}", file=sys.stderr)
        return EXIT_INPUT
    except SolverError as exc:
        print(f"enginedyn: solver failed: {as_flags(str(exc))}", file=sys.stderr)
        return EXIT_SOLVER
    except KeyboardInterrupt:
        print("enginedyn: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

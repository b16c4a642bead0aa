"""Misfire cycle by cycle: the transient motion over a whole trace fitted by least squares (docs/identification.md).

The model's ODE in the flywheel angle (the orbit ODE of :mod:`.periodic`: ``dy/ds`` and
``dt/ds = 1/omega``) is collocated at Gauss–Legendre points on a mesh over the trace's angle
span, with a boundary on every edge of the trace, every dead centre of every throw and every
cycle start; the state at the first edge is free (no periodicity). One NLP, the least squares of
the whitened residuals under the equations:

    min 1/2 sum_i w_i^2 (v_i - (dphi_i / T_i) (1 - (e_end - e_start) / dphi_i))^2 + 1/2 |e|^2 + priors
    s.t. collocation and continuity equations G(w, p_k(m, beta0, keys)) = 0 on every interval k,

where ``T_i`` is the time of trace interval ``i`` (the sum of the quadratures of its mesh
intervals), ``e`` the tooth errors (as in :mod:`.identify`), and the parameters of interval ``k``
carry the misfire level of the firing that each cylinder's expansion stroke there belongs to.
A firing is cylinder ``j`` in cycle ``c``: its expansion stroke starts at the throw angle
``4 pi c + phi_j`` (cycle ``c`` starts at cylinder 1's firing TDC, ``4 pi c``). Every firing
whose expansion stroke the trace covers is an unknown, not bounded to [0, 1], with a prior about
the config's level: weak (standard deviation 1000) where the trace covers 45 deg of the stroke or
more, of standard deviation 10 where it covers less (a level fixed at the config's would be
wrong for a cylinder cut at the trace's end); the complete cycles' are reported.
The load torque is a constant of the whole trace (``load_model="step"``: it steps once, its change
and angle two more unknowns, the step ramped over STEP_RAMP so that the fit is smooth in the
angle); the ``fit`` keys are constants too. A key whose column of the reduced
Jacobian (the residuals' in initial state, levels, keys and tooth errors) lies in the span of the
others is reported as undetermined. A fitted TDC offset (``sensor.tdc_offset_deg``) moves the
edges against the mesh: the interval times then run between the orbit's passages of the moved
edges (:func:`_tdc_shift`).

The fit is solved by Gauss–Newton steps of the fit condensed window by window (a window: from one
cycle start to the next; multiple shooting): the node values inside each window eliminated along
its equations (an initial-value problem from the window's first state), the windows' first
states kept as unknowns with the continuity between windows as constraints. Its Gauss–Newton
system ``[[J^T J, C^T], [C, 0]]`` is sparse, its size linear in the cycles; the covariance is
the inverse's block of the levels and keys (one sparse LU). From the start (the measured speeds)
every window is first moved onto its equations by Newton steps; every step moves every unknown
and meets the linearised continuity, Newton steps then bring each window's node values back onto
its equations, and the step is taken when it lowers ``1/2 |r|^2 + penalty |continuity|_1``
(Armijo), else damped (Levenberg–Marquardt) until it does. IPOPT (Gauss–Newton Hessian, the keys
and tooth errors as its parameters) is the fallback from where no damping helps. The last step,
below the tolerance, is taken too, so that the fit ends at one point whatever the path. A load
step is started at the cycle start of the largest score (:func:`_step_start`), or where the caller
puts it (``load_step_start``: no test of the score), and its angle found by Brent's search on the
fit with it held. The intervals are linearised (the Gauss–Newton
covariance) but for the fitted keys and a load step's angle, whose intervals are their profile
likelihood's (:func:`profile_side`: the fit repeated with the unknown held), and for the other
unknowns' along those profiles (:func:`curve_interval`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.optimize import minimize_scalar
from scipy.stats import chi2

from ..config import Config
from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..io.traces import Trace
from ..models import EngineModel, build_model
from ..physics.cycle import CYCLE
from ..results import CycleEstimate
from ..sensors.trace import DEFAULT_TOOTH_ERROR_DEG
from . import periodic
from .collocation import GaussLegendre, PeriodicCollocation, node_angles
from .fit_keys import TDC_OFFSET_KEY, TDC_WINDOW, fit_keys, tdc_start_shift
from .identify import WIDE_INTERVAL, Z95, EdgePassage, parameter_map, reserved_keys
from .layout import VectorLayout

DEFAULT_DEGREE = 3  # collocation degree: order 6 at the edges, on intervals of one tooth
MAX_WIDTH = CYCLE / 64  # [rad] wider intervals (a wheel's gap, a coarse wheel) are split
SAME_ANGLE = 1e-9  # [rad] boundaries closer than this are one
MIN_OVERLAP = math.pi / 4  # [rad] a firing whose expansion stroke overlaps the trace by less has SHORT_PRIOR
LEVEL_PRIOR = 1e3  # prior standard deviation of a level around the config's [-]
SHORT_PRIOR = 10.0  # that of a level whose firing the trace covers by less than MIN_OVERLAP [-]
UNDETERMINED = 1.0  # a 95 % half-width above this times the value: the data do not determine the key
MISFIRED = 0.5  # a level whose 95 % interval lies above this is a misfire
# the largest mean level of a fit of an engine: a cylinder that misfires completely does no
# indicated work in the ideal cycle (level 1) and a little negative work in a real one (pumping and
# heat losses, up to about a tenth of its work when it fires); an ignition cut's fit scatters about 1
MAX_MEAN_LEVEL = 1.2
LOAD_MODELS = ("constant", "step")
STEP_RAMP = MAX_WIDTH  # [rad] a fitted load step ramps linearly over this flywheel angle
STEP_ANGLE_TOLERANCE = 1e-2  # [cycles] of Brent's search for a load step's angle (its 95 % interval: tenths of a cycle)
STEP_LEVEL = 0.05  # a load step is fitted when its score exceeds the chi^2(1) quantile of 1 - this / candidates
DEFAULT_MAX_ITERATIONS = 100
PROFILE_EXPANSIONS = 3  # doublings of the distance to the linearised 95 % endpoint tried before a profile's side is open
PROFILE_REFINEMENTS = 4  # secant steps on the signed root of the profile's chi^2 rise to its 95 % level, at most
PROFILE_TOLERANCE = 0.02  # on that signed root: the endpoint's chi^2 rise within about 0.08 of the level
PROFILE_BOUND = 0.99  # a profile's evaluations stop this share of the way to a finite bound (a singular model there)
CURVE_POINTS = 81  # along the signed root from -Z95 to Z95, for the intervals that follow a profile
BARELY = 0.2  # a profile interval's side this share longer or shorter than the linearised one: the key is barely determined
OUTER_TOLERANCE = 1e-3  # the steps end when each moves less than this times its standard deviation
SIGMA_TOLERANCE = 1e-10  # relative change of the noise level from the residuals that ends the steps too (it
# weighs the data against the tooth errors' prior: settled, the fit ends at one point whatever the path)
NEWTON_STEPS = 6  # onto the windows' equations after a Gauss–Newton step, at most
DAMPING_TRIALS = 8  # Marquardt dampings of a step tried until one lowers the merit function; then IPOPT
MIN_DAMPING, DAMPING_FACTOR = 1e-4, 10.0  # the first damping tried, its factor per failure (and per success down)
ARMIJO = 1e-4  # the share of the predicted decrease of the merit function a step must achieve
BACKTRACK = (1.0, 0.5, 0.25)  # the shares of the Gauss–Newton step tried before Marquardt's damping
MERIT_ROUNDING = 1e-10  # a predicted decrease below this times the merit function is taken untested
CONSTRAINT_TOLERANCE = 1e-10  # IPOPT's and Newton's on the equations (scaled node values)
COVARIANCE_BLOCK = 256  # right-hand sides per solve with the LU factors
MAX_INTERVALS = 500_000  # mesh intervals at most (memory: about 16 kB each, 1.9 GB peak at 1000 cycles of 116 edges)


# ------------------------------------------------------------------------------------------
# The mesh over the trace and the firings it covers


@dataclass(frozen=True)
class _Grid:
    """Mesh over a trace's angle span and which level each cylinder uses on each interval."""

    mesh: np.ndarray  # (K + 1,) flywheel angle [rad]
    row_of: np.ndarray  # (K,) the trace interval (row i to row i + 1) each mesh interval lies in (-1, n_d: the margins)
    firings: np.ndarray  # (n_f, 2) (cycle, cylinder from 0) of every fitted level
    prior_std: np.ndarray  # (n_f,) the standard deviation of its prior about the config's level
    level_of: np.ndarray  # (K, N) the firing whose level cylinder j has on interval k; -1: the config's
    cycles: np.ndarray  # the complete cycles


def _grid(firing_angles: np.ndarray, angle: np.ndarray, margin: float = 0.0) -> _Grid:
    """The mesh through the edges ``angle`` [rad], the dead centres and the cycle starts, and the
    firings; the mesh reaches ``margin`` [rad] beyond the first and the last edge (where a fitted
    TDC offset may move them)."""
    a0, a1 = float(angle[0]), float(angle[-1])
    m0, m1 = a0 - margin, a1 + margin
    phi = np.mod(np.asarray(firing_angles, dtype=float), CYCLE)
    turns = np.arange(math.floor(m0 / math.pi) - 1, math.ceil(m1 / math.pi) + 2) * math.pi
    kinks = np.concatenate([(np.mod(phi, math.pi)[:, None] + turns[None, :]).ravel(),
                            CYCLE * np.arange(math.ceil(m0 / CYCLE), math.floor(m1 / CYCLE) + 1)])
    kinks = kinks[(kinks > m0 + SAME_ANGLE) & (kinks < m1 - SAME_ANGLE)]
    points = np.sort(np.concatenate([angle, kinks, [m0, m1] if margin > 0 else []]))
    keep = np.concatenate([[True], np.diff(points) > SAME_ANGLE])
    points = points[keep]
    parts = np.ceil(np.diff(points) / MAX_WIDTH - 1e-9).astype(int)
    start = np.repeat(points[:-1], parts)
    step = np.repeat(np.diff(points) / parts, parts)
    offset = np.arange(parts.sum()) - np.repeat(np.cumsum(parts) - parts, parts)
    mesh = np.append(start + offset * step, m1)
    mid = 0.5 * (mesh[:-1] + mesh[1:])
    row_of = np.searchsorted(angle, mid) - 1
    firings, prior = [], {}
    for j, p in enumerate(phi):
        for c in range(math.floor((a0 - p - math.pi) / CYCLE) - 1, math.ceil((a1 - p) / CYCLE) + 2):
            begin = CYCLE * c + p  # the expansion stroke [begin, begin + pi]
            overlap = min(begin + math.pi, a1) - max(begin, a0)
            if overlap > 0:  # the trace sees its stroke: a little of it, and the level is hardly known
                firings.append((c, j))
                prior[(c, j)] = LEVEL_PRIOR if overlap >= MIN_OVERLAP else SHORT_PRIOR
    firings = np.array(sorted(firings), dtype=int).reshape(-1, 2)
    index = {(int(c), int(j)): f for f, (c, j) in enumerate(firings)}
    # cylinder j's cycle c owns its throw angles from pi before its firing TDC to 3 pi after it,
    # so that its expansion stroke lies inside, however far a twist moves the mesh from the throw
    owner = np.floor((mid[:, None] - phi[None, :] + math.pi) / CYCLE).astype(int)
    level_of = np.array([[index.get((int(c), j), -1) for j, c in enumerate(row)] for row in owner], dtype=int)
    cycles = np.arange(math.ceil(a0 / CYCLE - 1e-9), math.floor(a1 / CYCLE + 1e-9))
    return _Grid(mesh=mesh, row_of=row_of, firings=firings, prior_std=np.array([prior[(int(c), int(j))] for c, j in firings]),
                 level_of=level_of, cycles=cycles)


def _tooth_edges(angle_deg: np.ndarray) -> tuple[np.ndarray, int]:
    """The index of every row's edge among the wheel's edges (angles modulo 360 deg) and their number."""
    keys = np.round(np.mod(angle_deg, 360.0), 6)
    keys[keys == 360.0] = 0.0
    edges, index = np.unique(keys, return_inverse=True)
    return index.ravel(), int(edges.size)


# ------------------------------------------------------------------------------------------
# The NLP


@dataclass(frozen=True, eq=False)
class _CycleNlp:
    solver: ca.Function  # IPOPT on x[own] with the fit keys and tooth errors as parameters after q
    own: np.ndarray  # the entries of x that are IPOPT's unknowns
    jac_g: ca.Function  # (x, q) -> (g, dg/dx)
    residuals: ca.Function  # (x, q) -> (r, dr/dx, fitted speeds as measured, model speeds, mesh interval times)
    layout: VectorLayout  # of q: the measured speeds and their weights, the tooth-error level
    n_w: int
    n_f: int
    n_g: int
    n_e: int


def _pattern(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, list[int]]:
    """The sparsity with entries at (rows, cols) and the permutation taking the entries to its nonzeros."""
    perm = np.lexsort((rows, cols))
    colind = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n_cols))])
    return ca.Sparsity(n_rows, n_cols, colind.tolist(), rows[perm].tolist()), perm.tolist()


def _dm(n_rows: int, n_cols: int, rows, cols, values) -> ca.DM:
    """A sparse DM with ``values`` at (rows, cols), distinct places."""
    rows, cols = np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)
    pattern, perm = _pattern(n_rows, n_cols, rows, cols)
    return ca.DM(pattern, np.asarray(values, dtype=float)[perm])


def _sparse(n_rows: int, n_cols: int, rows, cols, entries: ca.MX) -> ca.MX:
    """An MX matrix with ``entries`` (in the order of ``rows``, ``cols``) at those places."""
    rows, cols = np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)
    pattern, perm = _pattern(n_rows, n_cols, rows, cols)
    return ca.MX(pattern, entries[perm])


def _step_share(mesh: np.ndarray, angle: ca.MX) -> tuple[ca.MX, ca.MX]:
    """A load step at ``angle`` [rad] as every mesh interval's mean load: the share (1 x K) of the
    step in each interval's mean (``mesh`` [rad]) and its derivative in the angle [1/rad]. The
    step ramps linearly over STEP_RAMP about its angle, so that the shares are smooth in it."""
    width = ca.DM(np.diff(mesh)).T
    u1, u0 = (ca.DM(mesh[1:]).T - angle) / STEP_RAMP, (ca.DM(mesh[:-1]).T - angle) / STEP_RAMP
    ramp = lambda u: ca.fmin(ca.fmax(u + 0.5, 0), 1)  # noqa: E731 - the ramp and its integral
    integral = lambda u: 0.5 * ramp(u) ** 2 + ca.fmax(u - 0.5, 0)  # noqa: E731
    return STEP_RAMP / width * (integral(u1) - integral(u0)), -(ramp(u1) - ramp(u0)) / width


def _build_nlp(model: EngineModel, grid: _Grid, angle: np.ndarray, edge_index: np.ndarray, n_e: int,
               base: np.ndarray, columns: np.ndarray, scale: np.ndarray, offset: np.ndarray,
               level_prior: np.ndarray, degree: int, max_iterations: int,
               tdc: tuple[int, float, float] | None = None, step: bool = False) -> _CycleNlp:
    """The NLP of one trace: ``x = [w; levels; scaled keys (load torque first); tooth errors]``.

    ``base`` (n_p, K): the parameters of every interval without the fitted ones; ``columns``
    (n_p, n_g): the parameter vector's change per unit of each scaled key; ``tdc``: the key that
    is the TDC offset, its deg per unit and its start [deg], at which ``angle`` are the model's;
    ``step``: keys 1 and 2 are a load step's change (in units of the load torque's) and flywheel
    angle [CYCLE] (their columns zero): on every mesh interval the load torque changes by the
    change times the share of the interval past that angle (:func:`_step_share`).
    """
    n = model.cylinders
    mesh = grid.mesh
    k_n = mesh.size - 1
    colloc = PeriodicCollocation(ode=periodic.compiled_orbit_ode(model.functions).ode, intervals=k_n, degree=degree,
                                 period=float(mesh[-1] - mesh[0]))
    ny = colloc.ny
    width, n_res = ny * (degree + 1), ny * degree
    n_p, n_g = columns.shape
    n_f = grid.firings.shape[0]
    n_d = angle.size - 1
    n_w = k_n * width
    (yb, _, _, p, _, _), res, end, quad = colloc.interval_expressions
    a_sym = ca.SX.sym("A", n_p, n_g)
    misfire = ca.vertcat(*(p[model.parameter_index(f"operating_point.misfire.{j + 1}")] for j in range(n)))
    dense = lambda outputs: {k: ca.densify(v) for k, v in outputs.items()}  # noqa: E731 - NumPy-ordered nonzeros
    # three views of an interval: the equations (g), with their Jacobian blocks (jac_g), and the
    # time over it with its gradient (the objective, which needs only 1/omega at the nodes)
    views = {
        "equations": colloc.interval_view("cycle_interval", dense({"res": res, "end": end})),
        "jacobian": colloc.interval_view("cycle_interval_jacobian", dense({
            "res": res, "end": end, "J_res": ca.jacobian(res, yb), "J_end": ca.jacobian(end, yb),
            "J_m": ca.jacobian(res, misfire), "J_g": ca.jtimes(res, p, a_sym)}), {"A": a_sym}),
        "time": colloc.interval_view("cycle_interval_time", dense({"quad": quad, "J_quad": ca.jacobian(quad, yb)})),
    }
    maps = {name: view.map(f"{name}_map", "serial", k_n, [4, 5, 6] if name == "jacobian" else [4, 5], [])
            for name, view in views.items()}

    layout = VectorLayout("cycle_parameters", (("mean", n_d), ("weights", n_d), ("tooth_error", 1), ("objective_scale", 1)))
    q, part = layout.symbols()
    w, levels, beta, fixed, e = (ca.MX.sym(name, size) for name, size in (
        ("w", n_w), ("m", n_f), ("beta0", 1), ("keys", n_g - 1), ("e", n_e)))
    keys = ca.vertcat(beta, fixed)
    x = ca.vertcat(w, levels, keys, e)
    n_x = x.size1()

    # the parameters of every interval: base + keys + the level each cylinder has there
    k_idx, j_idx = np.nonzero(grid.level_of >= 0)
    select = _dm(k_n * n, n_f, k_idx * n + j_idx, grid.level_of[k_idx, j_idx], np.ones(k_idx.size))
    embed = np.zeros((n_p, n))
    for j in range(n):
        embed[model.parameter_index(f"operating_point.misfire.{j + 1}"), j] = 1.0
    params = (ca.DM(base) + ca.repmat(ca.mtimes(ca.DM(columns), keys), 1, k_n)
              + ca.mtimes(ca.DM(embed), ca.reshape(ca.mtimes(select, levels), n, k_n)))
    if step:
        share, d_share = _step_share(mesh, CYCLE * keys[2])
        params += ca.mtimes(ca.DM(columns[:, 0]), keys[1] * share)
    blocks = ca.reshape(w, width, k_n)
    s0, h = ca.DM(mesh[:-1]).T, ca.DM(np.diff(mesh)).T
    sc, off = ca.DM(scale), ca.DM(offset)

    def constraints(res_m, end_m):
        return ca.vertcat(ca.vec(res_m), ca.vec(blocks[:ny, 1:] - end_m[:, :-1]))

    res_p, end_p = maps["equations"](blocks, s0, h, params, sc, off)
    res_f, end_f, j_res, j_end, j_m, j_g = maps["jacobian"](blocks, s0, h, params, sc, off, ca.DM(columns))
    quad_f, j_quad = maps["time"](blocks, s0, h, params, sc, off)

    # the constraint Jacobian from the intervals' blocks
    r0 = k_n * n_res
    k, jj, i = np.meshgrid(np.arange(k_n), np.arange(width), np.arange(n_res), indexing="ij")
    rows = [(k * n_res + i).ravel()]
    cols = [(k * width + jj).ravel()]
    order = [((k * width + jj) * n_res + i).ravel()]  # place in vec(J_res)
    k, jj, i = np.meshgrid(np.arange(k_n - 1), np.arange(width), np.arange(ny), indexing="ij")
    rows_end, cols_end, order_end = (r0 + k * ny + i).ravel(), (k * width + jj).ravel(), ((k * width + jj) * ny + i).ravel()
    k, i = np.meshgrid(np.arange(k_n - 1), np.arange(ny), indexing="ij")
    rows_one, cols_one = (r0 + k * ny + i).ravel(), ((k + 1) * width + i).ravel()
    kf, jf = np.nonzero(grid.level_of >= 0)
    i = np.arange(n_res)
    rows_m = (kf[:, None] * n_res + i[None, :]).ravel()
    cols_m = np.repeat(n_w + grid.level_of[kf, jf], n_res)
    order_m = ((kf[:, None] * n + jf[:, None]) * n_res + i[None, :]).ravel()
    column_keys = np.setdiff1d(np.arange(n_g), [1, 2] if step else [])  # the keys acting through their columns
    k, gi, i = np.meshgrid(np.arange(k_n), column_keys, np.arange(n_res), indexing="ij")
    rows_g, cols_g, order_g = (k * n_res + i).ravel(), (n_w + n_f + gi).ravel(), ((k * n_g + gi) * n_res + i).ravel()
    rows = np.concatenate([rows[0], rows_end, rows_one, rows_m, rows_g])
    cols = np.concatenate([cols[0], cols_end, cols_one, cols_m, cols_g])
    entries = ca.vertcat(ca.vec(j_res)[order[0].tolist()], -ca.vec(j_end)[order_end.tolist()], ca.DM.ones(rows_one.size),
                         ca.vec(j_m)[order_m.tolist()], ca.vec(j_g)[order_g.tolist()])
    if step:  # the step's change and angle act through the load torque's column, interval by interval
        j_load = j_g[:, list(range(0, k_n * n_g, n_g))]
        rows = np.concatenate([rows, np.arange(k_n * n_res), np.arange(k_n * n_res)])
        cols = np.concatenate([cols, np.full(k_n * n_res, n_w + n_f + 1), np.full(k_n * n_res, n_w + n_f + 2)])
        entries = ca.vertcat(entries, ca.vec(j_load * ca.repmat(share, n_res, 1)),
                             ca.vec(j_load * ca.repmat(keys[1] * CYCLE * d_share, n_res, 1)))
    n_c = r0 + (k_n - 1) * ny
    g_jac = _sparse(n_c, n_x, rows, cols, entries)

    # the residuals: measured minus predicted mean speed of every trace interval, whitened
    step = np.diff(angle)
    seen = np.flatnonzero((grid.row_of >= 0) & (grid.row_of < n_d))  # the mesh intervals between the edges
    sum_rows = _dm(n_d, k_n, grid.row_of[seen], seen, np.ones(seen.size))
    shift_times, edge_shift = _tdc_shift(colloc, mesh, angle, w, ca.DM(scale), ca.DM(offset), keys, tdc)
    edges = _dm(n_d, n_e, np.concatenate([np.arange(n_d)] * 2), np.concatenate([edge_index[1:], edge_index[:-1]]),
                np.concatenate([np.ones(n_d), -np.ones(n_d)])) if n_e else None

    def residual(quad_m):
        times = ca.mtimes(sum_rows, quad_m.T) + shift_times
        predicted = ca.DM(step) / times
        distortion = part.tooth_error * ca.mtimes(edges, e) / ca.DM(step) if n_e else 0
        fitted = predicted * (1 - distortion)
        r = ca.vertcat(part.weights * (part.mean - fitted), e, (levels - ca.DM(level_prior)) / ca.DM(grid.prior_std))
        return r, fitted, predicted, times, distortion

    r_f, fitted, predicted, times, distortion = residual(quad_f)
    coeff = part.weights * predicted * (1 - distortion) / times  # d r_i / d T_i
    coeff_k = ca.vec(ca.repmat(ca.reshape(coeff[grid.row_of[seen].tolist()], 1, seen.size), width, 1))
    k, jj = np.meshgrid(seen, np.arange(width), indexing="ij")
    jr_rows = [grid.row_of[k].ravel()]
    jr_cols = [(k * width + jj).ravel()]
    jr_entries = [ca.vec(j_quad)[(k * width + jj).ravel().tolist()] * coeff_k]
    if n_e:
        tooth = part.weights * predicted * part.tooth_error / ca.DM(step)
        jr_rows.append(np.concatenate([np.arange(n_d)] * 2))
        jr_cols.append(n_w + n_f + n_g + np.concatenate([edge_index[1:], edge_index[:-1]]))
        jr_entries.append(ca.vertcat(tooth, -tooth))
    n_prior = n_e + n_f
    jr_rows.append(n_d + np.arange(n_prior))
    jr_cols.append(np.concatenate([n_w + n_f + n_g + np.arange(n_e), n_w + np.arange(n_f)]))
    jr_entries.append(ca.DM(np.concatenate([np.ones(n_e), 1 / grid.prior_std])))
    # duplicate places (an edge that starts and ends a trace interval of 360 deg) add up
    jr = _sparse(n_d + n_prior, n_x, np.concatenate(jr_rows), np.concatenate(jr_cols), ca.vertcat(*jr_entries))
    if tdc is not None:  # the times between the shifted edges: their derivatives in w and the offset
        jr += ca.vertcat(ca.mtimes(ca.diag(coeff), ca.jacobian(shift_times, x)), ca.MX(n_prior, n_x))

    # IPOPT sees the objective times c^2 (c = noise level / its nominal value): the same
    # tolerances whatever the weights
    c2 = part.objective_scale ** 2
    # IPOPT's unknowns: all but the fit keys and the tooth errors, which are its parameters (set by
    # the Gauss–Newton steps of identify_cycles)
    xs, qs = ca.vertcat(w, levels, beta), ca.vertcat(q, fixed, e)
    own = list(range(n_w + n_f + 1))
    jr_s = jr[:, own]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_c)
    opts = {
        "print_time": False,
        "grad_f": ca.Function("grad_f", [xs, qs], [0.5 * c2 * ca.sumsqr(r_f), c2 * ca.mtimes(jr_s.T, r_f)], ["x", "p"],
                              ["f", "grad_f_x"]),
        "jac_g": ca.Function("jac_g", [xs, qs], [constraints(res_f, end_f), g_jac[:, own]], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [xs, qs, lam_f, lam_g], [ca.triu(lam_f * c2 * ca.mtimes(jr_s.T, jr_s))],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-6, "ipopt.constr_viol_tol": CONSTRAINT_TOLERANCE,
        "ipopt.max_iter": max_iterations, "ipopt.nlp_scaling_method": "none",
        "ipopt.mumps_pivot_order": 5,  # METIS: the dense load-torque column
    }
    solver = ca.nlpsol("identify_cycles", "ipopt", {"x": xs, "p": qs, "f": 0.5 * c2 * ca.sumsqr(r_f),
                                                     "g": constraints(res_p, end_p)}, opts)
    return _CycleNlp(
        solver=solver, own=np.asarray(own), jac_g=ca.Function("jac_g", [x, q], [constraints(res_f, end_f), g_jac]),
        residuals=ca.Function("residuals", [x, q], [r_f, jr, fitted, predicted, quad_f.T, edge_shift],
                              ["x", "p"], ["r", "J_r", "fitted", "predicted", "quad", "edge_shift"]),
        layout=layout, n_w=n_w, n_f=n_f, n_g=n_g, n_e=n_e)


def _tdc_shift(colloc: PeriodicCollocation, mesh: np.ndarray, angle: np.ndarray, w: ca.MX, scale: ca.DM,
               offset: ca.DM, keys: ca.MX, tdc: tuple[int, float, float] | None) -> tuple[ca.MX, ca.MX]:
    """The change of every trace interval's time (n_d) when the edges move from ``angle`` [rad]
    to ``angle - delta`` (delta: the fitted TDC offset less its start), and the time by which each
    edge's passage comes earlier (n_d + 1): the quadrature of ``1/omega`` of the collocation
    polynomials between the two (:class:`.identify.EdgePassage`, within TDC_WINDOW of the edge)."""
    if tdc is None:
        return ca.MX.zeros(angle.size - 1), ca.MX.zeros(angle.size)
    g, per_unit, start = tdc
    delta = math.radians(1.0) * (per_unit * keys[g] - start)
    ny, width = colloc.ny, colloc.degree + 1
    speed = offset[ny - 1] + scale[ny - 1] * w[(np.arange((mesh.size - 1) * width) * ny + ny - 1).tolist()]
    passage = EdgePassage.build(mesh, angle)
    omega = passage.polynomials(colloc.scheme, speed)
    earlier = passage.times(omega, ca.DM(angle)) - passage.times(omega, ca.DM(angle) - delta)
    return earlier[:-1] - earlier[1:], earlier


def _scipy(m: ca.DM) -> sp.csc_matrix:
    """A CasADi sparse matrix as a SciPy one."""
    m = ca.DM(m)
    colind, row = m.sparsity().get_ccs()
    return sp.csc_matrix((np.asarray(m.nonzeros()), row, colind), shape=m.shape)


@dataclass(frozen=True)
class _Windows:
    """The mesh intervals parted into windows, from one cycle start to the next: where every
    window's first state and the other node values lie in x, and which equations lie inside the
    windows (each an initial-value problem from its first state) and which tie a window to the
    one before."""

    shoot: np.ndarray  # the places in x of every window's first state (ny each)
    rest: np.ndarray  # the places in x of the other node values, window by window
    inner: np.ndarray  # the rows of g inside the windows
    boundary: np.ndarray  # the rows of g of the continuity at every window's start but the first
    row_window: np.ndarray  # the window of every inner row
    rest_start: np.ndarray  # (windows + 1,) where each window's node values start in ``rest``


def _windows(nlp: _CycleNlp, window_of: np.ndarray, ny: int) -> _Windows:
    """The windows of the mesh intervals ``window_of`` (non-decreasing from 0)."""
    n_w, k_n = nlp.n_w, window_of.size
    width = n_w // k_n
    n_res = width - ny
    first = np.flatnonzero(np.diff(np.concatenate([[-1], window_of])))  # every window's first interval
    shoot = (first[:, None] * width + np.arange(ny)[None, :]).ravel()
    rest = np.setdiff1d(np.arange(n_w), shoot)
    r0 = k_n * n_res
    boundary = (r0 + (first[1:, None] - 1) * ny + np.arange(ny)[None, :]).ravel()
    inner = np.setdiff1d(np.arange(r0 + (k_n - 1) * ny), boundary)
    row_window = np.concatenate([np.repeat(window_of, n_res), np.repeat(window_of[:-1], ny)])[inner]
    rest_start = np.searchsorted(window_of[rest // width], np.arange(window_of[-1] + 2))
    return _Windows(shoot=shoot, rest=rest, inner=inner, boundary=boundary,
                    row_window=row_window, rest_start=rest_start)


@dataclass(frozen=True)
class _Condensed:
    """The linearised fit with the node values eliminated window by window: the unknowns
    ``v = [s; levels; scaled keys; tooth errors]``, ``s`` the state at every window's first node."""

    jr: sp.csc_matrix  # the residuals' Jacobian in v
    bc: sp.csc_matrix  # the Jacobian in v of the continuity at every window's start but the first
    n_s: int  # the shooting states' number (ny per window)
    shoot: np.ndarray  # their places in x
    rest: np.ndarray  # the places in x of the other node values
    d: sp.csc_matrix  # those node values' derivative in [s; levels; keys]
    jr_rest: sp.csc_matrix  # the residuals' Jacobian in those node values
    bc_rest: sp.csc_matrix  # the continuity's

    def to_x(self, dv: np.ndarray, n_x: int) -> np.ndarray:
        """A change of ``v`` as the change of x it makes, the node values along the equations (to first order)."""
        n_w, n_theta = self.shoot.size + self.rest.size, self.d.shape[1]
        dx = np.zeros(n_x)
        dx[self.shoot] = dv[:self.n_s]
        dx[self.rest] = self.d @ dv[:n_theta]
        dx[n_w:n_w + dv.size - self.n_s] = dv[self.n_s:]
        return dx


def _condense(nlp: _CycleNlp, win: _Windows, x: np.ndarray, q: np.ndarray,
              g_jac: sp.csc_matrix | None = None) -> _Condensed:
    """The residuals and the windows' continuity as functions of the shooting states, levels and
    keys, the node values inside the windows eliminated along the collocation equations (an
    initial-value problem on each window: one sparse LU, one solve per set of columns that act on
    disjoint windows); linear in the number of cycles. ``g_jac``: the equations' Jacobian at x,
    if known."""
    g_jac = _scipy(nlp.jac_g(x, q)[1]) if g_jac is None else g_jac
    jr = _scipy(nlp.residuals(x, q)[1])
    n_w, shoot, rest = nlp.n_w, win.shoot, win.rest
    theta = np.concatenate([shoot, n_w + np.arange(nlp.n_f + nlp.n_g)])
    g_in = g_jac[win.inner].tocsc()
    lu = splu(g_in[:, rest].tocsc())
    rhs = -g_in[:, theta].tocsc()
    # the windows each column acts on (a range), and colours of columns acting on disjoint windows
    acts = [win.row_window[rhs.indices[rhs.indptr[c]:rhs.indptr[c + 1]]] for c in range(theta.size)]
    lo = np.array([a.min() if a.size else 0 for a in acts])
    hi = np.array([a.max() if a.size else -1 for a in acts])
    colour, last = np.empty(theta.size, dtype=int), []
    for c in np.lexsort((np.arange(theta.size), lo)):
        free = next((k for k, end in enumerate(last) if end < lo[c]), len(last))
        if free == len(last):
            last.append(0)
        last[free], colour[c] = hi[c], free
    packed = sp.csc_matrix((np.ones(theta.size), (np.arange(theta.size), colour)), shape=(theta.size, len(last)))
    solved = lu.solve(np.asarray((rhs @ packed).todense()))
    starts, ends = win.rest_start[lo], win.rest_start[hi + 1]
    d_rows = np.concatenate([np.arange(a, b) for a, b in zip(starts, ends)])
    d_vals = np.concatenate([solved[a:b, k] for a, b, k in zip(starts, ends, colour)])
    d = sp.csc_matrix((d_vals, d_rows, np.concatenate([[0], np.cumsum(ends - starts)])), shape=(rest.size, theta.size))
    jr = jr.tocsc()
    reduced = jr[:, theta] + jr[:, rest] @ d
    g_b = g_jac[win.boundary].tocsc()
    return _Condensed(jr=sp.hstack([reduced, jr[:, n_w + nlp.n_f + nlp.n_g:]]).tocsc(),
                      bc=sp.hstack([g_b[:, theta] + g_b[:, rest] @ d,
                                    sp.csc_matrix((win.boundary.size, nlp.n_e))]).tocsc(), n_s=shoot.size,
                      shoot=shoot, rest=rest, d=d, jr_rest=jr[:, rest], bc_rest=g_b[:, rest])


def _onto_windows(nlp: _CycleNlp, win: _Windows, x: np.ndarray,
                  q: np.ndarray) -> tuple[np.ndarray, np.ndarray, sp.csc_matrix] | None:
    """``x`` with the node values inside every window moved onto its equations by Newton steps
    (the initial-value problem from the window's first state, levels and keys held; one sparse
    LU a step), with the equations' values and Jacobian there; None unless NEWTON_STEPS meet
    them to CONSTRAINT_TOLERANCE."""
    for _ in range(NEWTON_STEPS + 1):
        g, jac = nlp.jac_g(x, q)
        g = np.asarray(g).ravel()
        if not np.all(np.isfinite(g)):
            return None
        jac = _scipy(jac)
        inner = g[win.inner]
        if np.max(np.abs(inner)) <= CONSTRAINT_TOLERANCE:
            return x, g, jac
        x = x.copy()
        try:
            x[win.rest] -= splu(jac[win.inner][:, win.rest].tocsc()).solve(inner)
        except RuntimeError:  # singular
            return None
    return None


class _Kkt:
    """The Gauss–Newton system of the condensed fit in the unknowns ``keep`` (the others held):
    ``[[J^T J, C^T], [C, 0]]``, ``C`` the windows' continuity, Jacobi-scaled (the levels of
    firings the trace barely covers carry little information), one sparse LU. Raises
    RuntimeError when the matrix is singular. ``damping``: Marquardt's, times the diagonal of
    ``J^T J`` added to it (0: Gauss–Newton)."""

    def __init__(self, red: _Condensed, keep: np.ndarray, damping: float = 0.0):
        j, c = red.jr[:, keep], red.bc[:, keep]
        self.j = j
        info = (j.T @ j).tocsc()
        diag = info.diagonal()
        self.d = 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0))
        scale = sp.diags(self.d)
        c = (c @ scale).tocsr()
        row = np.sqrt(np.asarray(c.multiply(c).sum(axis=1)).ravel())
        self.row = 1.0 / np.where(row > 0, row, 1.0)
        c = sp.diags(self.row) @ c
        kkt = sp.bmat([[scale @ info @ scale + damping * sp.identity(info.shape[0]), c.T], [c, None]], format="csc")
        self.size = kkt.shape[0]
        self.lu = splu(kkt)

    def step(self, r: np.ndarray, defect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Gauss–Newton step of the unknowns from residuals ``r`` that meets the linearised
        continuity ``C step = -defect``, and the continuity's multipliers."""
        rhs = np.zeros(self.size)
        rhs[:self.d.size] = -self.d * (self.j.T @ r)
        rhs[self.d.size:] = -self.row * defect
        solution = self.lu.solve(rhs)
        return self.d * solution[:self.d.size], self.row * solution[self.d.size:]

    def covariance(self, wanted: np.ndarray) -> np.ndarray:
        """The covariance block of the few unknowns ``wanted`` (indices into ``keep``)."""
        unit = np.zeros((self.size, wanted.size))
        unit[wanted, np.arange(wanted.size)] = 1.0
        return np.outer(self.d[wanted], self.d[wanted]) * self.lu.solve(unit)[wanted]

    def variances(self, wanted: np.ndarray) -> np.ndarray:
        """The diagonal entries ``wanted`` (indices into ``keep``) of the covariance, the inverse's block."""
        out = np.empty(wanted.size)
        for lo in range(0, wanted.size, COVARIANCE_BLOCK):
            cols = wanted[lo:lo + COVARIANCE_BLOCK]
            unit = np.zeros((self.size, cols.size))
            unit[cols, np.arange(cols.size)] = 1.0
            out[lo:lo + cols.size] = self.lu.solve(unit)[cols, np.arange(cols.size)]
        return self.d[wanted] ** 2 * out


def _confounded(red: _Condensed, columns: np.ndarray, held: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Which of ``columns`` (keys, in ``v``) lie in the span of the others (the keys before it
    included, those after it not, nor the ``held`` ones; to ``tol``, relative) as columns of the
    residuals' Jacobian in (initial state, levels, keys, tooth errors): the data cannot tell such
    a parameter from a combination of the others, whatever the noise."""
    n_v, n_s = red.jr.shape[1], red.n_s
    ny = n_s - red.bc.shape[0]
    later_states = np.arange(ny, n_s)
    lu = splu(red.bc[:, later_states].tocsc())  # the windows' states from the first one's and the keys
    out = np.zeros(columns.size, dtype=bool)
    for n_c, col in enumerate(columns):
        keep = np.setdiff1d(np.arange(n_v), np.concatenate([columns[n_c + 1:], held]))
        alone = red.jr[:, [col]].toarray().ravel() - red.jr[:, later_states] @ lu.solve(red.bc[:, [col]].toarray()).ravel()
        try:
            rest2 = 1.0 / _Kkt(red, keep).variances(np.searchsorted(keep, [col]))[0]
        except RuntimeError:  # exactly singular
            rest2 = 0.0
        out[n_c] = math.sqrt(max(rest2, 0.0)) <= tol * float(np.linalg.norm(alone))
    return out


def _reverse_cumsum(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """Sums from every index to the end along ``axis``."""
    return np.flip(np.cumsum(np.flip(a, axis), axis=axis), axis)


def _step_start(nlp: _CycleNlp, win: _Windows, x: np.ndarray, q: np.ndarray, keep: np.ndarray,
                multipliers: np.ndarray, starts: np.ndarray, mesh: np.ndarray) -> np.ndarray | None:
    """The start of a load step's change (scaled as the load torque) and angle [CYCLE] at the
    constant-load solution ``x`` (its continuity multipliers ``multipliers``): of the steps at
    every window's start (``starts`` [rad]; the first window's is the load torque itself), the
    one of the largest score ``g^2 / S`` (``g`` the Lagrangian's derivative in the step's change,
    ``S`` the Schur complement of its column in the Gauss–Newton system: the chi^2 by which it
    lowers the fit, linearised), its change ``-g / S``; None when no score exceeds the chi^2(1)
    quantile of ``1 - STEP_LEVEL / candidates``."""
    n_win = win.rest_start.size - 1
    if n_win < 2:
        return None
    red = _condense(nlp, win, x, q)
    kkt = _Kkt(red, keep)
    r = np.asarray(nlp.residuals(x, q)[0]).ravel()
    # the load torque's condensed column window by window: a step at window w's start is the sum from w on
    d_load = red.d[:, red.n_s + nlp.n_f].toarray().ravel()
    window = np.repeat(np.arange(n_win), np.diff(win.rest_start))
    split = sp.csc_matrix((d_load, (np.arange(d_load.size), window)), shape=(d_load.size, n_win))
    a_win, b_win = (red.jr_rest @ split).tocsc(), (red.bc_rest @ split).tocsc()
    g = _reverse_cumsum(a_win.T @ r + b_win.T @ multipliers)[1:]
    u = np.vstack([kkt.d[:, None] * _reverse_cumsum((kkt.j.T @ a_win).toarray(), axis=1)[:, 1:],
                   kkt.row[:, None] * _reverse_cumsum(b_win.toarray(), axis=1)[:, 1:]])
    schur = np.diagonal(_reverse_cumsum(_reverse_cumsum((a_win.T @ a_win).toarray(), 0), 1))[1:].copy()
    for lo in range(0, u.shape[1], COVARIANCE_BLOCK):
        part = u[:, lo:lo + COVARIANCE_BLOCK]
        schur[lo:lo + part.shape[1]] -= np.sum(part * kkt.lu.solve(part), axis=0)
    score = g ** 2 / np.maximum(schur, 1e-300)
    best = int(np.argmax(score))
    if score[best] < chi2.isf(STEP_LEVEL / score.size, 1):
        return None
    k = int(np.searchsorted(mesh, starts[best] + SAME_ANGLE)) - 1  # the first mesh interval of window best + 1
    return np.array([-g[best] / schur[best], 0.5 * (mesh[k] + mesh[k + 1]) / CYCLE])


# ------------------------------------------------------------------------------------------
# Profile-likelihood intervals


def profile_side(rise, value: float, step: float, bound: float) -> float | None:
    """One end of a 95 % profile-likelihood interval: where ``rise(v)``, the chi^2 by which the fit
    with the unknown held at ``v`` lies above the best (at ``value``; inf: the fit failed), reaches
    the chi^2(1) 95 % level going from ``value`` by ``step`` (the linearised half-width, signed)
    towards ``bound``. The distance doubles until the level is passed (PROFILE_EXPANSIONS times),
    then secant steps on the signed root ``sqrt(rise)``, linear in ``v`` where the fit is, find it.
    Returns ``bound`` if the rise stays below the level up to PROFILE_BOUND of the way there; None
    if it stays below after the doublings or a fit fails on the way (the side does not close)."""
    def excess(v: float) -> float:
        r = rise(v)
        return math.inf if math.isnan(r) else math.sqrt(max(r, 0.0)) - Z95

    inner, g_in = value, -Z95
    near = value + PROFILE_BOUND * (bound - value) if math.isfinite(bound) else bound
    for _ in range(PROFILE_EXPANSIONS + 1):
        v = value + step
        clamped = (v - near) * step >= 0
        v = near if clamped else v
        g = excess(v)
        if not math.isfinite(g):
            return None
        if abs(g) <= PROFILE_TOLERANCE:
            return v
        if g > 0:
            break
        if clamped:
            return bound
        inner, g_in, step = v, g, 2 * step
    else:
        return None
    outer, g_out = v, g
    for _ in range(PROFILE_REFINEMENTS):
        v = inner + (outer - inner) * g_in / (g_in - g_out)
        g = excess(v)
        if not math.isfinite(g):
            return None
        if abs(g) <= PROFILE_TOLERANCE:
            break
        inner, g_in, outer, g_out = (v, g, outer, g_out) if g < 0 else (inner, g_in, v, g)
    return v


def curve_interval(roots: np.ndarray, values: np.ndarray, stds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """95 % intervals of unknowns along the profile of another one: at points of that profile,
    ``roots`` (P,) the signed roots of its chi^2 rise, ``values`` (P, n) the unknowns' fitted values
    and ``stds`` (P, n) their standard deviations with it held (linearised); the hull over the curve
    of ``value -+ std sqrt(Z95^2 - root^2)``, values and stds linear in the root between the points.
    The profile likelihood of each unknown, taken as quadratic but along the curve: with values
    linear in the root and stds constant, the linearised interval ``Z95 sqrt(b^2 + std^2)``."""
    order = np.argsort(roots, kind="stable")
    r = np.linspace(-Z95, Z95, CURVE_POINTS)
    v = np.column_stack([np.interp(r, roots[order], values[order, i]) for i in range(values.shape[1])])
    w = np.column_stack([np.interp(r, roots[order], stds[order, i]) for i in range(stds.shape[1])])
    half = np.sqrt(np.maximum(Z95 ** 2 - r ** 2, 0.0))[:, None] * w
    return np.min(v - half, axis=0), np.max(v + half, axis=0)


# ------------------------------------------------------------------------------------------
# Start


def _start_nodes(model: EngineModel, p: np.ndarray, nodes_s: np.ndarray, angle: np.ndarray,
                 speed: np.ndarray) -> np.ndarray:
    """Orbit states at the node angles from the measured speeds: every speed as measured (each
    row's mean at the middle of its interval), the twists static."""
    mid = 0.5 * (angle[:-1] + angle[1:])
    omega = np.interp(nodes_s, mid, speed[1:])
    if model.kind == "rigid":
        return omega[:, None]
    twist = periodic.static_twists(model, p, float(np.mean(speed[1:])))
    return np.column_stack([np.broadcast_to(twist, (omega.size, twist.size)), *([omega] * (model.cylinders + 1))])


def _scaling(model: EngineModel, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(scale, offset)`` of the unknowns as the steady solver has them: one reference speed, twists by their size."""
    speed = np.array([not name.startswith("theta") for name in periodic.orbit_state_names(model)])
    offset = nodes.mean(axis=0)
    offset[speed] = offset[speed].mean()
    scale = np.where(speed, np.maximum(np.abs(offset), 1.0), np.maximum(np.abs(nodes).max(axis=0), 1e-4))
    return scale, offset


def _balancing_load(model: EngineModel, p: np.ndarray, angle: np.ndarray, speed: np.ndarray, time_s: np.ndarray) -> float:
    """beta0 [N m] from the energy balance (Eq. 19) over the trace with the kinetic energy it gains."""
    omega = float((angle[-1] - angle[0]) / time_s[-1])
    balance = model.energy_balance(p)
    d = model.derived(p)
    inertia = d["load_inertia"] + model.value("engine.valvetrain_inertia", p) + model.cylinders * d["mean_inertia"]
    gain = 0.5 * inertia * (speed[-1] ** 2 - speed[1] ** 2) / (angle[-1] - angle[0])
    return balance.balancing_constant(omega) - gain


# ------------------------------------------------------------------------------------------
# API


def check_load_model(load_model: str, per_cycle: bool = True) -> None:
    """InputError unless ``load_model`` is one of LOAD_MODELS and, for a load step, the fit is per cycle."""
    if load_model not in LOAD_MODELS:
        raise InputError(f"load_model: expected one of {', '.join(LOAD_MODELS)}, got {load_model!r}")
    if load_model != "constant" and not per_cycle:
        raise InputError(f"load_model {load_model!r}: the steady fit has one load torque; a load step needs per_cycle")


def check_load_step_start(start, load_model: str, clock: np.ndarray,
                          angle: np.ndarray) -> tuple[float, float] | None:
    """The flywheel angle [rad] and torque [N m] of a load step's given start ``(time_s, torque)``
    (``clock`` [s] the trace's time and ``angle`` [rad] its angle at every row); InputError unless
    the load model is ``step``, both are finite and the time lies inside the trace."""
    if start is None:
        return None
    if load_model != "step":
        raise InputError(f"load_step_start: needs load_model 'step', got {load_model!r}")
    try:
        time_s, torque = (float(v) for v in start)
    except (TypeError, ValueError):
        raise InputError(f"load_step_start: expected (time_s, torque), got {start!r}") from None
    if not (math.isfinite(time_s) and math.isfinite(torque)):
        raise InputError(f"load_step_start: expected finite (time_s, torque), got {start!r}")
    if not clock[0] < time_s < clock[-1]:
        raise InputError(f"load_step_start: time {time_s:g} s lies outside the trace ({clock[0]:g} to {clock[-1]:g} s)")
    return float(np.interp(time_s, clock, angle)), torque


def negative_work_warning(levels, load_torque: float) -> str | None:
    """A warning when the complete cycles' misfire levels ``levels`` (cycles x cylinders) average
    above ``MAX_MEAN_LEVEL``: the fitted cylinders then do negative indicated work on the whole, which
    no engine does, so the fit (with its ``--fit`` keys) has found an optimum of the trace that is not
    an engine's; None otherwise. (Not a failure: with keys free the levels' uncertainty along
    the valley of the inertia and their uniform change can be large, and a fitted coast-down,
    most of its levels at 1, may average 1.27.)"""
    levels = np.asarray(levels, dtype=float)
    if levels.size == 0 or not float(np.mean(levels)) > MAX_MEAN_LEVEL:
        return None
    return (f"the mean misfire level is {float(np.mean(levels)):.3g} > {MAX_MEAN_LEVEL:g}: the fitted cylinders do "
            f"negative indicated work (load torque {load_torque:.4g} N m), which no engine does; the fitted keys are "
            "probably wrong")


def identify_cycles(
    config: Config | EngineModel,
    trace: Trace,
    *,
    fit: list[str] | tuple[str, ...] = (),
    parameters: dict[str, float] | None = None,
    tooth_error_deg: float = DEFAULT_TOOTH_ERROR_DEG,
    noise_std: float | None = None,
    degree: int = DEFAULT_DEGREE,
    load_model: str = "constant",
    load_step_start: tuple[float, float] | None = None,
    profile: bool = True,
    on_failure: str = "raise",
) -> CycleEstimate:
    """Fit the indicated work of every cylinder in every cycle, the load torque and ``fit`` keys to a trace.

    The trace may start and end anywhere in a cycle and need not be steady. Each complete cycle
    (from cylinder 1's firing TDC, crank angle 0 mod 720 deg) is reported; the firings of the
    incomplete cycles at the ends are fitted as well but not reported.

    Parameters
    ----------
    config
        Validated config or built model: every parameter not fitted is taken from it, p_eff is
        the reference of the misfire levels (``1 - imep / p_eff``), its levels start the fit.
    trace
        A validated :class:`enginedyn.io.traces.Trace` whose rows are edges: ``speed_rad_s`` the
        mean speed since the previous row, of known phase.
    fit
        Dotted config keys of further numbers to estimate jointly (e.g. ``load.flywheel_inertia``,
        ``load.damping``, the wheel's ``sensor.tdc_offset_deg`` [deg]), each ``KEY`` or ``KEY=START``;
        one the data cannot determine is reported with value None and a warning.
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (no rebuild).
    tooth_error_deg
        Standard deviation of the crank-wheel edge positions [deg] (0: an ideal wheel).
    noise_std
        Speed noise standard deviation [rad/s]; default: from the residuals of the fit.
    degree
        Collocation degree on the intervals between edges (default 3).
    load_model
        ``"constant"``: one load torque over the trace; ``"step"``: the load torque changes once,
        at a fitted time by a fitted amount (``load_step`` of the result; none found: a warning and
        the constant fit).
    load_step_start
        ``(time_s, torque)``: with ``load_model="step"``, the step fitted from this time on the
        trace's clock [s] and torque after it [N m] (Brent's search within a cycle of that time),
        without the test of its score: e.g. a step known to be there, or a Cramér–Rao bound at
        the truth of a noise-free trace. Default None: the step started where its score is
        largest, fitted only when that passes its level.
    profile
        Profile-likelihood intervals of the ``fit`` keys and a load step's time, the other
        intervals along those profiles (default); False: all intervals linearised (the Gauss–Newton
        covariance; at the truth of a noise-free trace, the Cramér–Rao bound).
    on_failure
        When IPOPT does not converge: ``"raise"`` :class:`ConvergenceError` (with ``.result``),
        ``"warn"`` or ``"ignore"``, then return the estimate marked ``converged=False``.

    Returns
    -------
    CycleEstimate
        Per cycle and cylinder: imep [Pa], misfire level, 95 % intervals, misfired; the fitted
        keys, load torque [N m], residual RMS [rad/s], noise level [rad/s], warnings.
    """
    check_failure_policy(on_failure)
    if not isinstance(profile, bool):
        raise InputError(f"profile: expected True or False, got {profile!r}")
    t0 = time.perf_counter()
    model = config if isinstance(config, EngineModel) else build_model(config)
    p = model.parameters(parameters)
    if not isinstance(trace, Trace):
        raise InputError(f"trace: expected a Trace (enginedyn.read_trace), got {type(trace).__name__}")
    if not getattr(trace, "phase_known", True):
        raise InputError(f"{trace.source or 'trace'}: phase unknown (decoded without a cam signal); the per-cycle fit "
                         "needs the phase: decode with --cam-channel")
    if getattr(trace, "speed_kind", "mean") != "mean":
        raise InputError(f"{trace.source or 'trace'}: speed_kind {trace.speed_kind}; the per-cycle fit takes the mean "
                         "speed between edges")
    if model.kind == "flexible" and model.config.sensor is not None and model.config.sensor.location == "crank":
        raise InputError("sensor.location crank: the per-cycle fit of a flexible engine takes the flywheel's speed; "
                         "the steady identify fits a crank trace")
    if not (math.isfinite(tooth_error_deg) and tooth_error_deg >= 0):
        raise InputError(f"tooth_error_deg: must not be negative, got {tooth_error_deg}")
    if noise_std is not None and not (math.isfinite(noise_std) and noise_std > 0):
        raise InputError(f"noise_std: must be a positive number of rad/s, got {noise_std}")
    if not (isinstance(degree, int) and 1 <= degree <= 9):
        raise InputError(f"degree: expected an integer in 1..9, got {degree!r}")
    if isinstance(fit, str):
        fit = [fit]
    keys = fit_keys(model, list(fit), p, reserved=reserved_keys(model, p))

    angle_deg = trace.crank_angle_deg
    angle = np.radians(angle_deg + tdc_start_shift(model, p, keys))  # the model's crank angles (at a fitted offset's start)
    speed = trace.speed_rad_s
    check_load_model(load_model)
    measured_time = np.concatenate([[0.0], np.cumsum(np.diff(angle) / speed[1:])])
    clock = trace.time_s if trace.time_s is not None else measured_time  # the trace's time at every row [s]
    step_at = check_load_step_start(load_step_start, load_model, clock, angle)
    tdc_at = [g for g, k in enumerate(keys, start=3 if load_model == "step" else 1) if k.key == TDC_OFFSET_KEY]
    grid = _grid(model.config.firing_angles, angle, TDC_WINDOW if tdc_at else 0.0)
    if grid.cycles.size == 0:
        raise InputError(f"{trace.source or 'trace'}: covers {angle_deg[0]:.1f} to {angle_deg[-1]:.1f} deg, no complete "
                         "cycle (720 deg from cylinder 1's firing TDC, a multiple of 720 deg); the per-cycle fit needs one")
    if grid.mesh.size - 1 > MAX_INTERVALS:
        raise InputError(f"{trace.source or 'trace'}: {grid.cycles.size} cycles make {grid.mesh.size - 1} mesh intervals, "
                         f"more than the {MAX_INTERVALS} the per-cycle fit takes (memory); fit a shorter part")
    n = model.cylinders
    n_d = speed.size - 1

    # the parameters: the config's, the load torque and the keys as scaled columns
    pmap = parameter_map(model, p)
    beta0 = _balancing_load(model, p, angle, speed, measured_time)
    step = load_model == "step"
    n_load = 3 if step else 1  # the load torque, then a step's change (its units) and angle [CYCLE]
    key_scale = np.array([pmap.scale[n]] + [pmap.scale[n], CYCLE][:n_load - 1]
                         + [max(abs(k.start), 1e-12) if k.start else 1.0 for k in keys])
    n_g = n_load + len(keys)
    columns = np.zeros((p.size, n_g))
    columns[:, 0] = pmap.embed[:, n] * key_scale[0]
    base = p.copy()
    base[np.flatnonzero(pmap.embed[:, n])] = pmap.base[np.flatnonzero(pmap.embed[:, n])]
    for g, k in enumerate(keys, start=n_load):
        if k.index >= 0:  # (the TDC offset is no parameter of the dynamics)
            columns[k.index, g] = key_scale[g]
            base[k.index] = 0.0
    misfire_index = [model.parameter_index(f"operating_point.misfire.{j + 1}") for j in range(n)]
    config_levels = p[misfire_index]
    base_k = np.repeat(base[:, None], grid.mesh.size - 1, axis=1)
    for j, i in enumerate(misfire_index):
        base_k[i, grid.level_of[:, j] >= 0] = 0.0
    key_start = np.array([pmap.beta0_config] + [0.0] * (n_load - 1) + [k.start for k in keys]) / key_scale
    level_start = config_levels[grid.firings[:, 1]]

    teeth = tooth_error_deg > 0
    edge_index, n_edges = _tooth_edges(angle_deg)
    n_e = n_edges if teeth else 0
    nodes_s = node_angles(GaussLegendre(degree), grid.mesh).ravel()
    nodes = _start_nodes(model, p, nodes_s, angle, speed)
    scale, offset = _scaling(model, nodes)
    ny = nodes.shape[1]
    cfg_iter = model.config.solver.max_iterations
    tdc = (tdc_at[0], float(key_scale[tdc_at[0]]), keys[tdc_at[0] - n_load].start) if tdc_at else None
    nlp = _build_nlp(model, grid, angle, edge_index, n_e, base_k, columns, scale, offset, level_start, degree,
                     cfg_iter or DEFAULT_MAX_ITERATIONS, tdc, step)
    w0 = ((nodes - offset) / scale).ravel()
    start_keys = key_start.copy()
    start_keys[0] = beta0 / key_scale[0]
    x0 = np.concatenate([w0, level_start, start_keys, np.zeros(n_e)])
    tooth = math.radians(tooth_error_deg)

    nominal_sigma = 1e-3 * float(np.mean(speed))

    def parameters(sigma: float) -> np.ndarray:
        return nlp.layout.pack(mean=speed[1:], weights=np.full(n_d, 1.0 / sigma), tooth_error=tooth,
                               objective_scale=sigma / nominal_sigma)

    sigma = noise_std if noise_std is not None else nominal_sigma
    starts = CYCLE * np.arange(math.ceil(grid.mesh[0] / CYCLE), math.floor(grid.mesh[-1] / CYCLE) + 1)
    starts = starts[(starts > grid.mesh[0] + SAME_ANGLE) & (starts < grid.mesh[-1] - SAME_ANGLE)]
    window_of = np.searchsorted(starts, 0.5 * (grid.mesh[:-1] + grid.mesh[1:]))  # the cycle starts part the windows
    win = _windows(nlp, window_of, ny)
    n_s = win.shoot.size
    key_v = n_s + nlp.n_f + np.arange(n_g)  # the scaled keys in the condensed unknowns, the load torque first
    step_v = key_v[1:n_load]  # the step's change and angle: held (at no step) until the constant load fits
    confounded = np.zeros(len(keys), dtype=bool)
    if keys:  # a key the data cannot tell from the levels and the load torque stays at the config's value
        confounded = _confounded(_condense(nlp, win, x0, parameters(sigma)), key_v[n_load:], step_v)

    def solve(sigma: float, x_start: np.ndarray):
        """IPOPT from ``x_start`` with the fit keys and tooth errors at their values there; the full unknowns."""
        q = parameters(sigma)
        sol = nlp.solver(x0=x_start[nlp.own], p=np.concatenate([q, np.delete(x_start, nlp.own)]), lbg=0, ubg=0)
        x = x_start.copy()
        x[nlp.own] = np.asarray(sol["x"]).ravel()
        return q, x, dict(nlp.solver.stats())

    dof = max(n_d - (ny + nlp.n_f + n_g), 1)

    def residual_sigma(x: np.ndarray, q: np.ndarray) -> float:
        fitted = np.asarray(nlp.residuals(x, q)[2]).ravel()
        return max(float(np.sqrt(np.sum((speed[1:] - fitted) ** 2) / dof)), 1e-12 * float(np.mean(speed)))

    # Gauss–Newton steps of every unknown on the condensed fit, from the start moved onto every
    # window's equations, each tested on 1/2 |r|^2 + penalty |continuity|_1 and damped
    # (Levenberg–Marquardt) until it lowers that; IPOPT (on all but the keys and tooth errors)
    # only from where no damping does
    limit = cfg_iter or DEFAULT_MAX_ITERATIONS
    q = parameters(sigma)
    steps, ipopt_iterations = 0, None
    span = (float(angle[0]), float(angle[-1]))
    sigma_free = noise_std is None  # held during the profiles: their chi^2 rises are at the fit's noise level

    def admissible(x: np.ndarray, keep: np.ndarray) -> bool:
        """A fitted load step's angle within the trace (elsewhere the data say nothing of it)."""
        return not np.isin(step_v, keep).any() or span[0] < CYCLE * x[nlp.n_w + nlp.n_f + 2] < span[1]

    def gauss_newton(x: np.ndarray, keep: np.ndarray):
        """The fit from ``x`` in the unknowns ``keep`` (of v): x, settled, status, the last Gauss–Newton
        system and the continuity's multipliers."""
        nonlocal sigma, q, dof, steps, ipopt_iterations
        budget = steps + (ipopt_iterations or 0) + limit
        teeth_at = np.searchsorted(keep, key_v[-1] + 1 + np.arange(n_e))
        at, kkt, multipliers, penalty, damping = _onto_windows(nlp, win, x, q), None, None, 0.0, 0.0
        while True:
            if at is None:
                q, x, stats = solve(sigma, x)
                ipopt_iterations = (ipopt_iterations or 0) + int(stats["iter_count"])
                at = _onto_windows(nlp, win, x, q) if stats["success"] else None
                if at is None:
                    return x, False, f"IPOPT {stats['return_status']}", kkt, multipliers
            x, g, jac = at
            if steps + (ipopt_iterations or 0) >= budget:
                return x, False, "not settled", kkt, multipliers
            sigma_moved = False
            if sigma_free:  # from the residuals; with tooth errors it weighs the data against their prior
                new_sigma = residual_sigma(x, q)
                sigma_moved = abs(new_sigma - sigma) > SIGMA_TOLERANCE * sigma
                sigma = new_sigma
                q = parameters(sigma)
            r = np.asarray(nlp.residuals(x, q)[0]).ravel()
            defect = g[win.boundary]
            try:
                red = _condense(nlp, win, x, q, jac)
                kkt = _Kkt(red, keep)
            except RuntimeError:  # singular: far from a solution; marked not converged
                return x, False, "singular Gauss-Newton system", None, None
            dv = np.zeros(red.jr.shape[1])
            dv[keep], multipliers = kkt.step(r, defect)
            steps += 1
            if n_e:  # the residuals' degrees of freedom: the tooth errors take what their prior does not (its share
                # of the hat matrix's trace is their posterior variance in prior units); the windows' states
                # beyond the first are tied by the continuity constraints
                dof = max(n_d - (keep.size - (n_s - ny) - float(np.sum(kkt.variances(teeth_at)))), 1.0)
            j_step = red.jr @ dv
            dx = red.to_x(dv, x.size)
            # settled: the step below OUTER_TOLERANCE in the metric of the covariance (so every unknown's
            # below that of its standard deviation) and the windows continuous; that last step is taken
            # too, so that the fit ends at one point (to rounding) whatever the path
            if (not sigma_moved and j_step @ j_step < OUTER_TOLERANCE ** 2
                    and np.max(np.abs(defect), initial=0.0) <= CONSTRAINT_TOLERANCE):
                at = _onto_windows(nlp, win, x + dx, q)
                if at is None:
                    return x, False, "the last step leaves the equations", kkt, multipliers
                return at[0], True, "settled", kkt, multipliers
            penalty = max(penalty, 2.0 * float(np.max(np.abs(multipliers), initial=0.0)))
            merit = 0.5 * r @ r + penalty * np.sum(np.abs(defect))

            def lowers(dx: np.ndarray, slope: float):
                """The point ``x + dx`` moved onto the windows' equations, if it lowers the merit function enough."""
                trial = _onto_windows(nlp, win, x + dx, q) if admissible(x + dx, keep) else None
                if trial is not None:
                    r_t = np.asarray(nlp.residuals(trial[0], q)[0]).ravel()
                    if (-slope <= MERIT_ROUNDING * merit  # a gain below the merit's rounding: nothing to test
                            or 0.5 * r_t @ r_t + penalty * np.sum(np.abs(trial[1][win.boundary])) <= merit + ARMIJO * slope):
                        return trial
                return None

            at, backtracked = None, damping == 0
            if backtracked:  # the Gauss–Newton step, then shortened along it (a curved valley of a weakly determined
                # combination, where a Marquardt damping would stop it moving along the valley at all)
                slope = r @ j_step - penalty * np.sum(np.abs(defect))
                at = next((t for t in (lowers(share * dx, share * slope) for share in BACKTRACK) if t is not None), None)
                damping = MIN_DAMPING if at is None else 0.0
            for _ in range(0 if at is not None else DAMPING_TRIALS - backtracked):
                dv[keep] = _Kkt(red, keep, damping).step(r, defect)[0]
                j_step, dx = red.jr @ dv, red.to_x(dv, x.size)
                at = lowers(dx, r @ j_step - penalty * np.sum(np.abs(defect)))
                if at is not None:
                    damping = damping / DAMPING_FACTOR if damping > MIN_DAMPING else 0.0
                    break
                damping = damping * DAMPING_FACTOR

    keep = np.setdiff1d(np.arange(n_s + nlp.n_f + n_g + n_e), np.concatenate([key_v[n_load:][confounded], step_v]))
    x, converged, status, kkt, multipliers = gauss_newton(x0, keep)
    step_found = None
    if step and converged:  # the load step: started where given or where its score is largest, fitted with the rest
        step_found = (_step_start(nlp, win, x, q, keep, multipliers, starts, grid.mesh) if step_at is None else
                      np.array([step_at[1] / key_scale[0] - x[nlp.n_w + nlp.n_f], step_at[0] / CYCLE]))
        if step_found is not None:
            # the step's angle by Brent's search on the fit's merit with it held (the Gauss–Newton
            # steps in it crawl: the residuals' curvature in it rivals its information), about the
            # start by a cycle either way; the change fitted with the rest
            x = x.copy()
            x[nlp.n_w + nlp.n_f + 1:nlp.n_w + nlp.n_f + 3] = step_found
            keep = np.union1d(keep, step_v[:1])
            at_s = nlp.n_w + nlp.n_f + 2
            q_ref, fits = q, {}

            def angle_merit(angle_cycles: float) -> float:
                start = min(fits.values(), key=lambda f: f[0])[1] if fits else x
                trial = start.copy()
                trial[at_s] = angle_cycles
                fit = gauss_newton(trial, keep)
                r = np.asarray(nlp.residuals(fit[0], q_ref)[0]).ravel()
                fits[angle_cycles] = (0.5 * r @ r if fit[1] else math.inf, fit[0], fit)
                return fits[angle_cycles][0]

            lo, hi = max(step_found[1] - 1.0, span[0] / CYCLE), min(step_found[1] + 1.0, span[1] / CYCLE)
            minimize_scalar(angle_merit, bounds=(lo, hi), method="bounded", options={"xatol": STEP_ANGLE_TOLERANCE})
            x, converged, status, kkt, multipliers = min(fits.values(), key=lambda f: f[0])[2]
            keep = np.union1d(keep, step_v)
            if converged:  # the intervals with the angle as an unknown
                kkt = _Kkt(_condense(nlp, win, x, q), keep)
    fit_steps = steps
    out = nlp.residuals(x, q)
    fitted, predicted, quad, earlier = (np.asarray(out[i]).ravel() for i in (2, 3, 4, 5))
    levels = x[nlp.n_w:nlp.n_w + nlp.n_f]
    warnings = []
    # the 95 % intervals of the levels and the scaled keys (v from n_s on) and of the torque after a
    # step: linearised (the Gauss–Newton covariance), then, for the fitted keys and a step's angle,
    # from their profiles (below)
    estimate = x[nlp.n_w:nlp.n_w + nlp.n_f + n_g].copy()
    std = np.full(nlp.n_f + n_g, np.nan)
    after, after_std = estimate[nlp.n_f] + estimate[nlp.n_f + 1] if step else 0.0, math.nan
    wanted = np.intersect1d(np.arange(n_s, n_s + nlp.n_f + n_g), keep)
    try:
        kkt = kkt or _Kkt(_condense(nlp, win, x, q), keep)  # the last step's, or where the fit stopped
        std[wanted - n_s] = np.sqrt(np.maximum(kkt.variances(np.searchsorted(keep, wanted)), 0.0))
        if step_found is not None:
            after_std = math.sqrt(max(float(np.sum(kkt.covariance(np.searchsorted(keep, key_v[:2])))), 0.0))
    except RuntimeError as exc:  # singular far from a solution
        warnings.append(f"no intervals: {exc}")
    low, high = estimate - Z95 * std, estimate + Z95 * std
    after_ci = np.array([after - Z95 * after_std, after + Z95 * after_std])
    profiled, fits_of = [], 0
    if profile and converged and np.all(np.isfinite(std[wanted - n_s])):
        sigma_free = False
        r_best = np.asarray(nlp.residuals(x, q)[0]).ravel()
        cost = 0.5 * float(r_best @ r_best)

        def profile_of(index: int, held: np.ndarray, bounds: tuple[float, float]):
            """The 95 % profile-likelihood interval of the unknown ``v[index]`` (the fit with it and ``held``
            held, at the fit's noise level: its chi^2 rise at the chi^2(1) 95 % level) and the fits on
            the way ``(value, rise, x, Gauss–Newton system, unknowns)``; None for a side that does not close."""
            nonlocal fits_of
            at, kept, points = nlp.n_w + index - n_s, np.setdiff1d(keep, np.append(held, index)), []

            def rise(value: float) -> float:
                nonlocal fits_of
                trial = min(points, key=lambda f: abs(f[0] - value))[2].copy() if points else x.copy()
                trial[at] = value
                x_p, ok, _, kkt_p, _ = gauss_newton(trial, kept)
                fits_of += 1
                r_p = np.asarray(nlp.residuals(x_p, q)[0]).ravel()
                points.append((value, float(r_p @ r_p) - 2 * cost if ok else math.inf, x_p, kkt_p, kept))
                return points[-1][1]

            value, step_0 = x[at], Z95 * std[index - n_s]
            ends = [profile_side(rise, value, sign * step_0, bound) for sign, bound in zip((-1, 1), bounds)]
            return ends, points, kept

        def follow(index: int, points: list, kept: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """The intervals of the other unknowns (and of the torque after a step) along the profile of
            ``v[index]`` (:func:`curve_interval`)."""
            others = np.setdiff1d(wanted, [index])
            points = [(x[nlp.n_w + index - n_s], 0.0, x, _Kkt(_condense(nlp, win, x, q), kept), kept)] + [
                f for f in points if math.isfinite(f[1]) and f[3] is not None]
            roots, values, stds = [], [], []
            for value, rise, x_p, kkt_p, kept_p in points:
                var = np.full(others.size + 1, np.nan)
                var[:-1] = kkt_p.variances(np.searchsorted(kept_p, others))
                if step_found is not None:
                    var[-1] = float(np.sum(kkt_p.covariance(np.searchsorted(kept_p, key_v[:2]))))
                v_p = x_p[nlp.n_w + others - n_s]
                roots.append(math.copysign(math.sqrt(max(rise, 0.0)), value - x[nlp.n_w + index - n_s]))
                values.append(np.append(v_p, x_p[nlp.n_w + nlp.n_f] + x_p[nlp.n_w + nlp.n_f + 1] if step else 0.0))
                stds.append(np.sqrt(np.maximum(var, 0.0)))
            lo, hi = curve_interval(np.array(roots), np.array(values), np.array(stds))
            return others, lo, hi

        curves = []
        for g, k in enumerate(keys, start=n_load):  # every fitted key, the step's angle held
            if confounded[g - n_load]:
                continue
            ends, points, kept = profile_of(key_v[g], step_v[1:] if step_found is not None else step_v[:0],
                                         (k.lower / key_scale[g], k.upper / key_scale[g]))
            profiled.append(g)
            linear = (low[nlp.n_f + g], high[nlp.n_f + g])
            low[nlp.n_f + g], high[nlp.n_f + g] = (e if e is not None else math.nan for e in ends)
            sides = np.array([estimate[nlp.n_f + g] - low[nlp.n_f + g], high[nlp.n_f + g] - estimate[nlp.n_f + g]])
            if np.all(np.isfinite(sides)) and np.max(np.abs(sides / (Z95 * std[nlp.n_f + g]) - 1)) > BARELY:
                warnings.append(f"the data barely determine {k.key}: its 95 % profile-likelihood interval "
                                f"[{low[nlp.n_f + g] * key_scale[g]:.4g}, {high[nlp.n_f + g] * key_scale[g]:.4g}] is not "
                                f"the linearised [{linear[0] * key_scale[g]:.4g}, {linear[1] * key_scale[g]:.4g}]; the "
                                "other intervals follow its profile")
            curves.append(follow(key_v[g], points, kept))
        if curves:  # the other unknowns: the hull of their intervals along the profiles
            own = key_v[profiled]
            for i, (others, lo, hi) in enumerate(curves):
                take = ~np.isin(others, own)
                at, lo, hi = others[take] - n_s, lo[:-1][take], hi[:-1][take]
                low[at], high[at] = (lo, hi) if i == 0 else (np.minimum(low[at], lo), np.maximum(high[at], hi))
            if step_found is not None:
                after_ci = np.array([min(c[1][-1] for c in curves), max(c[2][-1] for c in curves)])
        if step_found is not None:  # the step's angle from its profile, the fitted keys free (Brent's best)
            (lo_a, hi_a), _, _ = profile_of(key_v[2], step_v[:0], (span[0] / CYCLE, span[1] / CYCLE))
            low[nlp.n_f + 2] = lo_a if lo_a is not None else span[0] / CYCLE
            high[nlp.n_f + 2] = hi_a if hi_a is not None else span[1] / CYCLE
    iterations = steps + (ipopt_iterations or 0)
    status = f"{status} after {fit_steps} Gauss-Newton steps" + (
        f" and {ipopt_iterations} IPOPT iterations" if ipopt_iterations is not None else "") + (
        f" (and {steps - fit_steps} in {fits_of} fits of the profiles)" if fits_of else "")

    key_values = estimate[nlp.n_f:] * key_scale
    key_low, key_high = low[nlp.n_f:] * key_scale, high[nlp.n_f:] * key_scale
    if tdc is not None and converged and abs(math.radians(key_values[tdc[0]] - tdc[2])) >= TDC_WINDOW:
        converged, status = False, (f"the fitted TDC offset {key_values[tdc[0]]:.4g} deg lies beyond the "
                                    f"{math.degrees(TDC_WINDOW):.4g} deg from its start {tdc[2]:g} deg that the fit covers: "
                                    f"start it nearer ({TDC_OFFSET_KEY}=START)")

    fitted_keys, undetermined = {}, []
    for g, k in enumerate(keys, start=n_load):
        half = max(key_values[g] - key_low[g], key_high[g] - key_values[g])
        if confounded[g - n_load] or not half <= UNDETERMINED * k.undetermined_above(key_values[g]):
            undetermined.append(k.key)
            fitted_keys[k.key] = {"value": None, "ci95": None}
        else:
            fitted_keys[k.key] = {"value": float(key_values[g]), "ci95": [float(key_low[g]), float(key_high[g])]}
    outside = [k.key for k in keys if fitted_keys[k.key]["value"] is not None
               and not k.lower <= fitted_keys[k.key]["value"] <= k.upper]
    if outside:
        warnings.append(f"the fitted {', '.join(outside)} lie(s) outside the physical range: the model does not fit the "
                        "trace with physical values (wrong config?)")
    if undetermined:
        warnings.append(f"the data do not determine {', '.join(undetermined)} (a combination of the other unknowns, or a 95 % "
                        "interval wider than the value itself or open): reported as null")
    p_eff_key = "operating_point.mean_effective_pressure"
    p_eff = fitted_keys.get(p_eff_key, {}).get("value") or model.value(p_eff_key, p)

    # times on the trace's clock: the row before the angle and the fitted time since
    mesh_time = np.concatenate([[0.0], np.cumsum(quad)])
    row_start = np.searchsorted(grid.mesh, angle[:-1] - SAME_ANGLE)

    def time_at(s: float) -> float:
        """The trace's time [s] at the flywheel angle ``s`` [rad] inside it (linear within a mesh interval)."""
        k = min(int(np.searchsorted(grid.mesh, s + SAME_ANGLE)) - 1, quad.size - 1)
        i = min(int(np.searchsorted(angle, s + SAME_ANGLE)) - 1, n_d - 1)
        inside = (s - grid.mesh[k]) / (grid.mesh[k + 1] - grid.mesh[k]) * quad[k]
        return float(clock[i] + mesh_time[k] + inside - mesh_time[row_start[i]] + earlier[i])

    cycles, wide = [], 0
    index = {(int(c), int(j)): f for f, (c, j) in enumerate(grid.firings)}
    for c in grid.cycles:
        f = [index[(int(c), j)] for j in range(n)]
        m, lo, hi = levels[f], low[f], high[f]
        wide += int(np.sum(hi - lo > WIDE_INTERVAL))
        cycles.append({
            "index": int(c),
            "start_time_s": time_at(CYCLE * c),
            "imep_pa": (p_eff * (1 - m)).tolist(),
            "imep_ci95": [[float(p_eff * (1 - b)), float(p_eff * (1 - a))] for a, b in zip(lo, hi)],
            "misfire": m.tolist(),
            "misfire_ci95": [[float(a), float(b)] for a, b in zip(lo, hi)],
            "misfired": [bool(a > MISFIRED) for a in lo],
        })
    if wide:
        warnings.append(f"{wide} level(s) have 95 % intervals wider than {WIDE_INTERVAL}: the data cannot tell whether "
                        "those cylinders fired")
    implausible = negative_work_warning([c["misfire"] for c in cycles], float(key_values[0]))
    if implausible:
        warnings.append(implausible)
    beta_half = max(key_values[0] - key_low[0], key_high[0] - key_values[0])
    if not beta_half <= UNDETERMINED * max(abs(key_values[0]), 1e-300):
        warnings.append(f"the data hardly determine the load torque ({key_values[0]:.4g}, 95 % interval "
                        f"[{key_low[0]:.4g}, {key_high[0]:.4g}] N m)")
    load_step = None
    if step_found is None and step:
        warnings.append("no load step: the score of a step at every cycle start stays below its 95 % level; "
                        "the load torque is constant")
    elif step:
        t_step = time_at(CYCLE * x[nlp.n_w + nlp.n_f + 2])
        times = [time_at(CYCLE * float(np.clip(a, *(np.array(span) / CYCLE)))) for a in (low[nlp.n_f + 2], high[nlp.n_f + 2])]
        load_step = {"time_s": {"value": t_step, "ci95": times},
                     "torque": {"value": float(after * key_scale[0]), "ci95": (after_ci * key_scale[0]).tolist()},
                     "change": {"value": float(key_values[1]), "ci95": [float(key_low[1]), float(key_high[1])]}}
    if noise_std is not None:
        chi = float(np.sqrt(np.sum((speed[1:] - fitted) ** 2) / dof)) / noise_std
        if chi > 2.0:
            warnings.append(f"the residuals are {chi:.1f}x the given noise: the model does not fit the trace "
                            "(wrong config, or tooth errors larger than assumed?)")
    result = CycleEstimate(
        cycles=cycles, fitted=fitted_keys, load_torque=float(key_values[0]),
        load_torque_ci95=[float(key_low[0]), float(key_high[0])],
        residual_rms=float(np.sqrt(np.mean((speed[1:] - fitted) ** 2))), noise_std=float(sigma),
        converged=converged, status=status, iterations=iterations, warnings=warnings,
        config_name=model.config.name, source=trace.source, p_eff=float(p_eff),
        fit_time_s=clock[1:], fit_measured=speed[1:].copy(), fit_predicted=fitted, fit_model=predicted,
        solve_time=time.perf_counter() - t0, load_model=load_model, load_step=load_step,
    )
    if not converged:
        return apply_failure_policy(result, on_failure, f"identify --per-cycle: {result.status}")
    return result

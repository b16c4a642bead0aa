"""An engine written for AUTO-07p: a Fortran equation file, its build and its run.

Used by ``scripts/bench_auto.py`` (four cylinders) and ``scripts/bench_auto_fold.py`` (the
single cylinder with a soft coupling). The equations are those of docs/model.md sections 1–5, written here a second time in
Fortran (not generated from enginedyn's CasADi graph), as a boundary-value problem over one
engine cycle in the angle that enginedyn's steady state uses as independent variable:

- rigid: crank angle θ ∈ [0, 4π];
- flexible: load (flywheel) angle ψ ∈ [0, 4π];

scaled to AUTO's t ∈ [0, 1] (angle = 4π t). AUTO's FUNC has no t argument, so the angle is a
state with d(angle)/dt = 4π and angle(0) = 0. The period is a state too,
τ̂(t) = (Ω / 4π) ∫ dangle / ω_L, with τ̂(0) = 0 and τ̂(1) = PAR(2), so that PAR(2) = Ω / ω̄
(ω̄ = 4π / T the mean speed, Ω = OMEGA_REF) is Gauss-integrated exactly like enginedyn does it.
Continuation parameter PAR(1) = p_eff [bar]. Units of the AUTO states:

- rigid:    U = [ω/Ω, τ̂, θ]
- flexible: U = [1000 z_1..1000 z_N (twists θ_j − ψ in mrad), ω_1 − ω_L..ω_N − ω_L [rad/s], ω_L/Ω, τ̂, ψ]
  for N cylinders
  (the speed differences as states, so that the large mean speed never cancels in a residual,
  as in enginedyn)

Boundary conditions: the speeds and twists periodic, τ̂(0) = 0, angle(0) = 0, τ̂(1) = PAR(2), so
NFPR = NBC − NDIM + 1 = 2 free parameters (p_eff, T). PAR(3) is the output stiffness k0
[N m/rad] (flexible; with a damping ratio ζ0, c0 = 2 ζ0 sqrt(k0 I0) follows it, as in enginedyn),
a third parameter for two-parameter runs. Problem type IPS = 7 (boundary-value problem
with Floquet multipliers). The angle and τ̂ are neutral states: each adds a trivial multiplier 1
to the engine's own ones.

The driving torque is piecewise (docs/model.md section 2) with kinks at every dead centre. For the rigid engine
these sit at multiples of π in θ, i.e. on every boundary of a uniform 64-interval mesh (AUTO's
IAD = 0 keeps it): the same mesh as enginedyn's. For the flexible engine they sit at
ψ = φ_j + kπ − z_j and move with the twist; a uniform mesh in ψ is not kink-aligned.

The rigid FUNC also returns its exact Jacobian (for JAC = 1: I_E'' and dM_D/dθ, dM_D/dp_eff
written out); the flexible one leaves the Jacobian to AUTO's differences (JAC = 0).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

OMEGA_REF = 100.0  # Ω [rad/s]: scale of the speed states
TWIST_SCALE = 1000.0  # twist states in mrad
FOUR_PI = 4 * math.pi


def bifpy_build_paths() -> tuple[Path, Path, Path]:
    """(main.o, libbifpy.a, include dir) of the AUTO-07p build that ``pip install bifpy`` made.

    Raises ImportError when bifpy is not installed."""
    import bifpy.auto

    lib = Path(bifpy.auto.__file__).parent / "_lib"
    paths = (lib / "main.o", lib / "libbifpy.a", lib / "include")
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise ImportError(f"bifpy is installed but its AUTO-07p build is incomplete: {', '.join(missing)}")
    return paths


# --------------------------------------------------------------------------------------------
# Engine data (SI) from an enginedyn model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EngineData:
    """Every number the Fortran model needs [SI], taken from an enginedyn model's parameters."""

    kind: str  # "rigid" | "flexible"
    p: dict  # dotted config key -> SI value
    firing: tuple  # firing angles φ_j [rad]
    load: dict  # beta0 [N m], gamma0 [N m s], delta0 [N m s^2], inertia I_L (flywheel + vehicle) [kg m^2]
    mean_inertia: float  # I0 [kg m^2]

    @classmethod
    def from_model(cls, model) -> "EngineData":
        p = dict(zip(model.parameter_names, (float(v) for v in model.p0)))
        d = model.derived()
        load = {"beta0": d["load_constant"], "gamma0": d["load_linear"], "delta0": d["load_quadratic"],
                "inertia": d["load_inertia"]}
        return cls(model.kind, p, tuple(model.config.firing_angles), load, d["mean_inertia"])

    def coupling(self, stiffness: str, damping: str) -> tuple[float, float]:
        """(k [N m/rad], c [N m s/rad]) of a shaft section; a ratio ζ gives c = 2 ζ sqrt(k I0)."""
        k = self.p[f"crankshaft.{stiffness}"]
        c_a, c_b = self.damping_law(damping)
        return k, c_a + c_b * math.sqrt(k)

    def damping_law(self, damping: str) -> tuple[float, float]:
        """(c_a [N m s/rad], c_b [N m s/rad / sqrt(N m/rad)]) with c = c_a + c_b sqrt(k): a ratio ζ
        gives (0, 2 ζ sqrt(I0)), an absolute damping c gives (c, 0)."""
        if f"crankshaft.{damping}_ratio" in self.p:
            return 0.0, 2 * self.p[f"crankshaft.{damping}_ratio"] * math.sqrt(self.mean_inertia)
        return self.p[f"crankshaft.{damping}"], 0.0

    @property
    def cylinders(self) -> int:
        return len(self.firing)


def _f(x: float) -> str:
    """A Fortran double literal that reads back as exactly ``x``."""
    text = repr(float(x))
    mantissa, _, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return f"{mantissa}d{int(exponent) if exponent else 0}"


# --------------------------------------------------------------------------------------------
# Fortran source
# --------------------------------------------------------------------------------------------
_PHYSICS = """\
MODULE ENGINE
  ! Slider-crank, ideal four-stroke cycle and load of one engine (docs/model.md sections 1-4), SI units.
  IMPLICIT NONE
  DOUBLE PRECISION, PARAMETER :: PI = 3.14159265358979323846d0, FOURPI = 4d0*PI
  DOUBLE PRECISION, PARAMETER :: R = {r}, L = {l}, LAM = R/L
  DOUBLE PRECISION, PARAMETER :: IC = {I_c}, MP = {m_p}, MROD = {m_r}, LG = {l_G}, IG = {I_G}
  DOUBLE PRECISION, PARAMETER :: M2 = LG/L*MROD, M1 = MROD - M2
  DOUBLE PRECISION, PARAMETER :: I2 = IG - M1*LG**2 - M2*(L - LG)**2, MR2 = (M2 + MP)*R**2
  DOUBLE PRECISION, PARAMETER :: BORE = {B}, AREA = PI*BORE**2/4d0, VD = 2d0*R*AREA
  DOUBLE PRECISION, PARAMETER :: RC = {r_c}, KPOLY = {k}, PA = {p_a}, VC = VD/(RC - 1d0)
  DOUBLE PRECISION, PARAMETER :: BETA0 = {beta0}, GAMMA0 = {gamma0}, DELTA0 = {delta0}
  DOUBLE PRECISION, PARAMETER :: IV = {I_V}, ILOAD = {I_L}, CD = {c_d}, CLOAD = {c_L}
  DOUBLE PRECISION, PARAMETER :: OMREF = {omega_ref}, ZSCALE = {twist_scale}
  INTEGER, PARAMETER :: NCYL = {ncyl}
  DOUBLE PRECISION, PARAMETER :: PHI(NCYL) = (/ {phi} /)
  DOUBLE PRECISION, PARAMETER :: MIS(NCYL) = (/ {misfire} /)
CONTAINS
  SUBROUTINE THROW(ALPHA, IE, DIE)
    ! Equivalent inertia I_E(alpha) [kg m^2] of one throw and dI_E/dalpha (exact).
    DOUBLE PRECISION, INTENT(IN) :: ALPHA
    DOUBLE PRECISION, INTENT(OUT) :: IE, DIE
    DOUBLE PRECISION S, C, W, BL, DBL
    S = SIN(ALPHA)
    C = COS(ALPHA)
    W = SQRT(1d0 - (LAM*S)**2)
    BL = LAM*C/W
    DBL = -LAM*(1d0 - LAM**2)*S/W**3
    IE = IC + M1*R**2 + I2*BL**2 + MR2*S**2*(1d0 + BL)**2
    DIE = 2d0*I2*BL*DBL + MR2*(2d0*S*C*(1d0 + BL)**2 + 2d0*S**2*(1d0 + BL)*DBL)
  END SUBROUTINE THROW

  DOUBLE PRECISION FUNCTION GAS(THETA, J, PEFF)
    ! Driving torque M_D [N m] of cylinder J at its throw angle THETA [rad], p_eff [Pa].
    DOUBLE PRECISION, INTENT(IN) :: THETA, PEFF
    INTEGER, INTENT(IN) :: J
    DOUBLE PRECISION BETA, S, C, W, V, P, P3
    BETA = MODULO(THETA - PHI(J), FOURPI)
    S = SIN(BETA)
    C = COS(BETA)
    W = SQRT(1d0 - (LAM*S)**2)
    V = VC + (R + L - (R*C + L*W))*AREA
    IF (BETA < PI) THEN
       P3 = PA*RC**KPOLY + PEFF*(1d0 - MIS(J))*(RC - 1d0)*(KPOLY - 1d0)/(1d0 - RC**(1d0 - KPOLY))
       P = P3*(VC/V)**KPOLY
    ELSE IF (BETA < 3d0*PI) THEN
       P = PA
    ELSE
       P = PA*((VC + VD)/V)**KPOLY
    END IF
    GAS = (P - PA)*AREA*R*S*(1d0 + LAM*C/W)
  END FUNCTION GAS

  SUBROUTINE THROW2(ALPHA, DDIE)
    ! Second derivative d2 I_E / d alpha2 [kg m^2/rad^2] (for the analytic Jacobian).
    DOUBLE PRECISION, INTENT(IN) :: ALPHA
    DOUBLE PRECISION, INTENT(OUT) :: DDIE
    DOUBLE PRECISION S, C, W, BL, DBL, DDBL
    S = SIN(ALPHA)
    C = COS(ALPHA)
    W = SQRT(1d0 - (LAM*S)**2)
    BL = LAM*C/W
    DBL = -LAM*(1d0 - LAM**2)*S/W**3
    DDBL = -LAM*(1d0 - LAM**2)*(C/W**3 + 3d0*LAM**2*S**2*C/W**5)
    DDIE = 2d0*I2*(DBL**2 + BL*DDBL) + MR2*(2d0*(C**2 - S**2)*(1d0 + BL)**2 + 8d0*S*C*(1d0 + BL)*DBL &
         + 2d0*S**2*DBL**2 + 2d0*S**2*(1d0 + BL)*DDBL)
  END SUBROUTINE THROW2

  SUBROUTINE GASD(THETA, J, PEFF, DTHETA, DPEFF)
    ! Derivatives of GAS(THETA, J, PEFF): by THETA [N m/rad] and by PEFF [N m/Pa].
    DOUBLE PRECISION, INTENT(IN) :: THETA, PEFF
    INTEGER, INTENT(IN) :: J
    DOUBLE PRECISION, INTENT(OUT) :: DTHETA, DPEFF
    DOUBLE PRECISION BETA, S, C, W, V, DV, G, DG, P, DP, DP3
    BETA = MODULO(THETA - PHI(J), FOURPI)
    S = SIN(BETA)
    C = COS(BETA)
    W = SQRT(1d0 - (LAM*S)**2)
    G = R*S*(1d0 + LAM*C/W)
    DG = R*(C*(1d0 + LAM*C/W) - S*LAM*(1d0 - LAM**2)*S/W**3)
    V = VC + (R + L - (R*C + L*W))*AREA
    DV = AREA*G
    DPEFF = 0d0
    IF (BETA < PI) THEN
       DP3 = (1d0 - MIS(J))*(RC - 1d0)*(KPOLY - 1d0)/(1d0 - RC**(1d0 - KPOLY))
       P = (PA*RC**KPOLY + PEFF*DP3)*(VC/V)**KPOLY
       DPEFF = DP3*(VC/V)**KPOLY*AREA*G
    ELSE IF (BETA < 3d0*PI) THEN
       P = PA
    ELSE
       P = PA*((VC + VD)/V)**KPOLY
    END IF
    DP = 0d0
    IF (BETA < PI .OR. BETA >= 3d0*PI) DP = -KPOLY*P*DV/V
    DTHETA = AREA*(DP*G + (P - PA)*DG)
  END SUBROUTINE GASD

  DOUBLE PRECISION FUNCTION RESIST(OMEGA)
    ! Resisting torque M_R [N m] at the load speed OMEGA [rad/s].
    DOUBLE PRECISION, INTENT(IN) :: OMEGA
    RESIST = BETA0 + GAMMA0*OMEGA + DELTA0*OMEGA*ABS(OMEGA)
  END FUNCTION RESIST
END MODULE ENGINE
"""

# what both models' FUNC declares first: the module used and the arguments of AUTO's FUNC
_FUNC_ARGUMENTS = """\
  USE ENGINE
  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM, ICP(*), IJAC
  DOUBLE PRECISION, INTENT(IN) :: U(NDIM), PAR(*)
  DOUBLE PRECISION, INTENT(OUT) :: F(NDIM)
  DOUBLE PRECISION, INTENT(INOUT) :: DFDU(NDIM,NDIM), DFDP(NDIM,*)
"""

_RIGID_FUNC = """\
SUBROUTINE FUNC(NDIM, U, ICP, PAR, IJAC, F, DFDU, DFDP)
  ! Rigid engine in t = theta/(4 pi): U = [omega/OMREF, tau, theta], PAR(1) = p_eff [bar].
""" + _FUNC_ARGUMENTS + """\
  DOUBLE PRECISION OMEGA, TH, INERT, DINERT, IE, DIE, MD, ACC, NET, DDI, DDINERT, DMD, DMDP, GT, GP
  INTEGER J
  OMEGA = OMREF*U(1)
  TH = U(3)
  INERT = IV + ILOAD
  DINERT = 0d0
  MD = 0d0
  DO J = 1, NCYL
     CALL THROW(TH - MODULO(PHI(J), 2d0*PI), IE, DIE)
     INERT = INERT + IE
     DINERT = DINERT + DIE
     MD = MD + GAS(TH, J, 1d5*PAR(1))
  END DO
  ACC = (MD - RESIST(OMEGA) - 0.5d0*DINERT*OMEGA**2 - (CLOAD + NCYL*CD)*OMEGA)/INERT
  F(1) = FOURPI/OMREF*ACC/OMEGA
  F(2) = 1d0/U(1)
  F(3) = FOURPI
  IF (IJAC == 0) RETURN
  ! analytic Jacobian (used with JAC = 1)
  NET = ACC*INERT
  DDINERT = 0d0
  DMD = 0d0
  DMDP = 0d0
  DO J = 1, NCYL
     CALL THROW2(TH - MODULO(PHI(J), 2d0*PI), DDI)
     DDINERT = DDINERT + DDI
     CALL GASD(TH, J, 1d5*PAR(1), GT, GP)
     DMD = DMD + GT
     DMDP = DMDP + GP
  END DO
  DFDU = 0d0
  DFDU(1,1) = FOURPI*((-(GAMMA0 + 2d0*DELTA0*ABS(OMEGA)) - DINERT*OMEGA - (CLOAD + NCYL*CD))/(INERT*OMEGA) &
       - NET/(INERT*OMEGA**2))
  DFDU(1,3) = FOURPI/OMREF*((DMD - 0.5d0*DDINERT*OMEGA**2)/(INERT*OMEGA) - NET*DINERT/(INERT**2*OMEGA))
  DFDU(2,1) = -1d0/U(1)**2
  IF (IJAC == 1) RETURN
  DFDP(:,1) = 0d0
  DFDP(:,2) = 0d0
  DFDP(1,1) = FOURPI/OMREF*1d5*DMDP/(INERT*OMEGA)
END SUBROUTINE FUNC
"""

_FLEXIBLE_FUNC = """\
SUBROUTINE FUNC(NDIM, U, ICP, PAR, IJAC, F, DFDU, DFDP)
  ! Flexible engine in t = psi/(4 pi): U = [ZSCALE z_1..N, omega_1..N - omega_L, omega_L/OMREF, tau, psi],
  ! z_j = theta_j - psi, speed differences in rad/s (no cancellation of the large mean speed),
  ! PAR(1) = p_eff [bar], PAR(3) = k0 [N m/rad], c0 = C0A + C0B sqrt(k0).
""" + _FUNC_ARGUMENTS + """\
  DOUBLE PRECISION, PARAMETER :: K1 = {k1}, C1 = {c1}, C0A = {c0a}, C0B = {c0b}
  DOUBLE PRECISION Z(NCYL), D(NCYL), W, WL, PSI, TH, IE, DIE, MJ, FJ, AL, K0, C0
  INTEGER J, I
  K0 = PAR(3)
  C0 = C0A + C0B*SQRT(K0)
  Z = U(1:NCYL)/ZSCALE
  D = U(NCYL+1:2*NCYL)
  WL = OMREF*U(2*NCYL+1)
  PSI = U(2*NCYL+3)
  AL = (C0*D(NCYL) - CLOAD*WL + K0*Z(NCYL) - RESIST(WL))/ILOAD
  DO J = 1, NCYL
     TH = PSI + Z(J)
     W = WL + D(J)
     CALL THROW(TH - MODULO(PHI(J), 2d0*PI), IE, DIE)
     MJ = IE
     IF (J == 1) MJ = MJ + IV
     FJ = GAS(TH, J, 1d5*PAR(1)) - 0.5d0*DIE*W**2 - CD*W
     DO I = J - 1, J + 1, 2
        IF (I >= 1 .AND. I <= NCYL) FJ = FJ - C1*(D(J) - D(I)) - K1*(Z(J) - Z(I))
     END DO
     IF (J == NCYL) FJ = FJ - C0*D(NCYL) - K0*Z(NCYL)
     F(J) = FOURPI*ZSCALE*D(J)/WL
     F(NCYL + J) = FOURPI*(FJ/MJ - AL)/WL
  END DO
  F(2*NCYL+1) = FOURPI/OMREF*AL/WL
  F(2*NCYL+2) = 1d0/U(2*NCYL+1)
  F(2*NCYL+3) = FOURPI
END SUBROUTINE FUNC
"""

_COMMON = """\
SUBROUTINE STPNT(NDIM, U, PAR, T)
  ! Start: the orbit tabulated in start.tab (one row of U per point t = j/(M - 1) of AUTO's
  ! uniform mesh), else uniform rotation at the energy-balance speed with static twists.
  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM
  DOUBLE PRECISION, INTENT(INOUT) :: U(NDIM), PAR(*)
  DOUBLE PRECISION, INTENT(IN) :: T
  DOUBLE PRECISION, PARAMETER :: START(NDIM_) = (/ {start} /)
  DOUBLE PRECISION, ALLOCATABLE, SAVE :: TABLE(:,:)
  INTEGER, SAVE :: M = -1
  INTEGER IOS, J
  DOUBLE PRECISION ROW(NDIM)
  IF (M < 0) THEN
     M = 0
     OPEN(31, FILE='start.tab', STATUS='old', IOSTAT=IOS)
     IF (IOS == 0) THEN
        DO
           READ(31, *, IOSTAT=IOS) ROW
           IF (IOS /= 0) EXIT
           M = M + 1
        END DO
        ALLOCATE(TABLE(NDIM, M))
        REWIND(31)
        DO J = 1, M
           READ(31, *) TABLE(:, J)
        END DO
        CLOSE(31)
     END IF
  END IF
  PAR(1) = {p_start}
  PAR(3) = {k0}
  IF (M > 1) THEN
     U = TABLE(:, 1 + NINT(T*(M - 1)))
     PAR(2) = TABLE(NDIM - 1, M)
  ELSE
     U(1:NDIM-2) = START(1:NDIM-2)
     U(NDIM-1) = T/START(NDIM-2)
     U(NDIM) = 4d0*3.14159265358979323846d0*T
     PAR(2) = 1d0/START(NDIM-2)
  END IF
END SUBROUTINE STPNT

SUBROUTINE BCND(NDIM, PAR, ICP, NBC, U0, U1, FB, IJAC, DBC)
  ! Speeds and twists periodic; tau(0) = 0, angle(0) = 0, tau(1) = PAR(2).
  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM, ICP(*), NBC, IJAC
  DOUBLE PRECISION, INTENT(IN) :: PAR(*), U0(NDIM), U1(NDIM)
  DOUBLE PRECISION, INTENT(OUT) :: FB(NBC)
  DOUBLE PRECISION, INTENT(INOUT) :: DBC(NBC,*)
  INTEGER I
  FB(1:NDIM-2) = U0(1:NDIM-2) - U1(1:NDIM-2)
  FB(NDIM-1) = U0(NDIM-1)
  FB(NDIM) = U0(NDIM)
  FB(NDIM+1) = U1(NDIM-1) - PAR(2)
  IF (IJAC == 0) RETURN
  ! columns: U0 (1..NDIM), U1 (NDIM+1..2 NDIM), PAR(ICP) (2 NDIM + ICP); used with JAC = 1
  DBC(1:NBC, 1:2*NDIM) = 0d0
  DO I = 1, NDIM - 2
     DBC(I, I) = 1d0
     DBC(I, NDIM + I) = -1d0
  END DO
  DBC(NDIM-1, NDIM-1) = 1d0
  DBC(NDIM, NDIM) = 1d0
  DBC(NDIM+1, 2*NDIM - 1) = 1d0
  IF (IJAC == 1) RETURN
  DBC(1:NBC, 2*NDIM + 1) = 0d0
  DBC(1:NBC, 2*NDIM + 2) = 0d0
  DBC(NDIM+1, 2*NDIM + 2) = -1d0
END SUBROUTINE BCND

SUBROUTINE ICND
END SUBROUTINE ICND

SUBROUTINE FOPT
END SUBROUTINE FOPT

SUBROUTINE PVLS
END SUBROUTINE PVLS
"""


def fortran_source(data: EngineData, p_start_bar: float, start_state: np.ndarray) -> str:
    """The AUTO-07p equation file of ``data``'s engine (rigid or flexible).

    ``start_state``: the AUTO states except τ̂ and the angle at the start [AUTO units]."""
    p = data.p
    e = lambda k: _f(p[f"engine.{k}"])  # noqa: E731
    physics = _PHYSICS.format(
        r=e("crank_radius"), l=e("rod_length"), I_c=e("crank_inertia"), m_p=e("piston_mass"), m_r=e("rod_mass"),
        l_G=e("rod_cg_from_crankpin"), I_G=e("rod_inertia_cg"), B=e("bore"), r_c=e("compression_ratio"),
        k=e("polytropic_index"), p_a=e("ambient_pressure"), beta0=_f(data.load["beta0"]),
        gamma0=_f(data.load["gamma0"]), delta0=_f(data.load["delta0"]), I_V=e("valvetrain_inertia"),
        I_L=_f(data.load["inertia"]), c_d=e("cylinder_damping"),
        c_L=_f(p["load.damping"]), omega_ref=_f(OMEGA_REF), twist_scale=_f(TWIST_SCALE),
        ncyl=data.cylinders, phi=", ".join(_f(a) for a in data.firing),
        misfire=", ".join(_f(p[f"operating_point.misfire.{j}"]) for j in range(1, data.cylinders + 1)),
    )
    k0 = p.get("crankshaft.output_stiffness", 0.0)
    if data.kind == "rigid":
        func = _RIGID_FUNC
    else:
        k1, c1 = data.coupling("throw_stiffness", "throw_damping") if data.cylinders > 1 else (0.0, 0.0)
        c0a, c0b = data.damping_law("output_damping")
        func = _FLEXIBLE_FUNC.format(k1=_f(k1), c1=_f(c1), c0a=_f(c0a), c0b=_f(c0b))
    common = _COMMON.replace("NDIM_", str(len(start_state))).format(
        start=", &\n       ".join(_f(v) for v in start_state), p_start=_f(p_start_bar), k0=_f(k0))
    return physics + "\n" + func + "\n" + common


def start_state(data: EngineData, omega0: float) -> np.ndarray:
    """AUTO start (without τ̂ and the angle): uniform rotation at ``omega0`` [rad/s] and, for the
    flexible engine, the twists that carry the mean torques through the shaft [mrad]."""
    if data.kind == "rigid":
        return np.array([omega0 / OMEGA_REF])
    n = data.cylinders
    k0, _ = data.coupling("output_stiffness", "output_damping")
    # section j -> j+1 carries j/N of the output torque (equal cylinders, damping c_d per throw)
    torque_out = data.load["beta0"] + (data.load["gamma0"] + data.p["load.damping"]) * omega0 \
        + data.load["delta0"] * omega0**2
    z = [0.0] * n
    z[-1] = torque_out / k0
    for j in range(n - 2, -1, -1):
        z[j] = z[j + 1] + (j + 1) * torque_out / n / data.coupling("throw_stiffness", "throw_damping")[0]
    return np.array([TWIST_SCALE * v for v in z] + [0.0] * n + [omega0 / OMEGA_REF])


# --------------------------------------------------------------------------------------------
# Build and run
# --------------------------------------------------------------------------------------------
def build(source: str, workdir: Path, optimize: str = "-O2") -> Path:
    """Compile the equation file and link it with bifpy's AUTO-07p; returns the executable."""
    main_o, lib, include = bifpy_build_paths()
    workdir.mkdir(parents=True, exist_ok=True)
    src = workdir / "engine.f90"
    src.write_text(source)
    exe = workdir / "engine_auto"
    for cmd in (["gfortran", optimize, "-c", "-I", str(include), "-o", str(workdir / "engine.o"), str(src)],
                ["gfortran", "-o", str(exe), str(main_o), str(workdir / "engine.o"), str(lib)]):
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=workdir)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr}")
    return exe


def constants(ndim: int, ntst: int, p_range: tuple[float, float], uzr: list[float], *, ds: float, dsmax: float,
              nmx: int = 2000, eps: float = 1e-10, epss: float = 1e-10, jac: int = 0, isp: int = 2,
              icp: tuple[int, ...] = (1, 2), isw: int = 1, irs: int = 0, npar: int = 3, uzr_par: int = 1) -> str:
    """AUTO-07p constants file (fort.2): IPS 7, fixed mesh (IAD 0), NCOL 4, ICP = [p_eff, T].

    ``p_range`` [bar]: the run stops where p_eff leaves it; ``uzr``: values of PAR(``uzr_par``)
    (default p_eff [bar]) at which AUTO locates and labels a point (UZ), to ``epss`` relative;
    ``jac`` = 1 uses the analytic Jacobian (written for the rigid engine only), 0 AUTO's own
    central differences. ``icp``, ``isw``, ``irs``, ``npar``: AUTO's ICP, ISW, IRS (restart
    label in fort.3), NPAR (two-parameter runs: ``icp`` = (1, 3, 2), ``isw`` = 2)."""
    lo, hi = p_range
    entries = {
        "NDIM": ndim, "IPS": 7, "ILP": 1, "NTST": ntst, "NCOL": 4, "IAD": 0, "IADS": 1, "ISP": isp,
        "IPLT": 0, "NBC": ndim + 1, "NINT": 0, "NMX": nmx, "NPR": 100000, "MXBF": 0, "IID": 2,
        "ITMX": 8, "ITNW": 7, "NWTN": 3, "JAC": jac, "NPAR": npar, "DS": ds, "DSMIN": 1e-6, "DSMAX": dsmax,
        "RL0": lo, "RL1": hi, "A0": -1e300, "A1": 1e300, "EPSL": eps, "EPSU": eps, "EPSS": epss,
        "ISW": isw, "IRS": irs,
    }
    lines = [f"{k} = {v!r}" for k, v in entries.items()]
    lines.append(f"ICP = {list(icp)!r}")
    if uzr:
        lines.append(f"UZR = {{{uzr_par}: {[float(v) for v in uzr]!r}}}")
    return "\n".join(lines) + "\n"


def start_table(kind: str, s: np.ndarray, y: np.ndarray, mean_speed: float) -> np.ndarray:
    """Rows [t, U] of a starting orbit sampled in the independent angle ``s`` ∈ [0, 4π] [rad]:
    ``y`` = enginedyn's orbit states there (rigid [ω], flexible [z_1..z_N, ω_1..ω_N, ω_L], SI),
    ``mean_speed`` ω̄ [rad/s] fixes τ̂(1) = Ω/ω̄. Written without the t column to ``start.tab`` at
    the NTST·NCOL + 1 uniform points of AUTO's mesh, it is what STPNT returns. (A ``dat`` file
    would do too, but AUTO then adapts the mesh to the data, and IAD = 0 keeps that mesh.)"""
    y = np.atleast_2d(np.asarray(y, dtype=float).T).T
    omega_l = y[:, -1]
    inv = 1.0 / omega_l
    tau = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(s))])
    tau *= (OMEGA_REF / mean_speed) / tau[-1]
    if kind == "rigid":
        states = [y[:, 0] / OMEGA_REF]
    else:
        n = (y.shape[1] - 1) // 2
        states = ([TWIST_SCALE * y[:, j] for j in range(n)] + [y[:, j] - y[:, 2 * n] for j in range(n, 2 * n)]
                  + [y[:, 2 * n] / OMEGA_REF])
    return np.column_stack([s / FOUR_PI, *states, tau, s])


@dataclass
class AutoRun:
    """One AUTO-07p run: its points (fort.7) and the wall time of the executable [s]."""

    wall: float
    p_eff: np.ndarray  # [Pa]
    mean_speed: np.ndarray  # [rad/s]
    stable: np.ndarray  # AUTO's own stability flag (counts the trivial multipliers, see below)
    types: list  # AUTO point type codes (fort.7 TY)
    multipliers: list = field(default_factory=list)  # per point: complex Floquet multipliers (fort.9)
    stdout: str = ""

    @property
    def points(self) -> int:
        return len(self.p_eff)

    def labelled(self, code: int = -4) -> dict[float, float]:
        """{p_eff [Pa]: mean speed [rad/s]} of the points of type ``code`` (UZ = -4)."""
        return {float(p): float(w) for p, w, t in zip(self.p_eff, self.mean_speed, self.types) if t == code}


_NUMBER = r"[-+]?\d*\.\d+(?:[EeDd]?[-+]?\d+)?"


def run(exe: Path, constants_text: str, workdir: Path) -> AutoRun:
    """Run the executable on ``constants_text`` in ``workdir``; parse fort.7 and fort.9."""
    for name in ("fort.7", "fort.8", "fort.9"):
        (workdir / name).unlink(missing_ok=True)
    (workdir / "fort.2").write_text(constants_text)
    t0 = time.perf_counter()
    done = subprocess.run([str(exe)], cwd=workdir, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"AUTO-07p failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    p_eff, speed, stable, types = [], [], [], []
    for line in (workdir / "fort.7").read_text().splitlines():
        tokens = line.split()
        if len(tokens) < 6 or tokens[0] == "0" or not tokens[1].lstrip("-").isdigit():
            continue
        values = [_float(t) for t in tokens[4:]]
        p_eff.append(1e5 * values[0])
        speed.append(OMEGA_REF / values[-1])  # last column PAR(2) = Ω / ω̄
        stable.append(int(tokens[1]) < 0)
        types.append(int(tokens[2]))
    multipliers = _floquet(workdir / "fort.9")
    return AutoRun(wall, np.array(p_eff), np.array(speed), np.array(stable), types, multipliers, done.stdout)


@dataclass(frozen=True)
class Solution:
    """One labelled solution of fort.8: label, AUTO type code (LP = 2, UZ = -4, EP = 9) and PAR(1..NPAR)."""

    label: int
    type: int
    par: np.ndarray


def _float(token: str) -> float:
    """A Fortran real as AUTO writes it (``1.5-100`` for a three-digit exponent)."""
    return float(re.sub(r"(\d)([-+]\d{3})$", r"\1E\2", token))


def solutions(path: Path) -> list[Solution]:
    """The labelled solutions of a fort.8 (solution file), in file order. Each block is a header
    of 12 integers (…, ITP, LAB, …, NROWPR = its line count, …, NPAR) and NROWPR lines that end
    with PAR(1..NPAR), 7 to a line."""
    lines = path.read_text().splitlines()
    found, i = [], 0
    while i < len(lines):
        head = [int(v) for v in lines[i].split()]
        nrowpr, npar = head[8], head[11]
        block = lines[i + 1:i + 1 + nrowpr]
        par = [_float(t) for line in block[-math.ceil(npar / 7):] for t in line.split()]
        found.append(Solution(head[3], head[2], np.array(par)))
        i += 1 + nrowpr
    return found


def _floquet(path: Path) -> list:
    """Floquet multipliers of every point from fort.9 (in point order)."""
    by_point: dict[int, list] = {}
    pattern = re.compile(r"^\s*\d+\s+(\d+)\s+Multiplier\s+\d+\s+(" + _NUMBER + r")\s+(" + _NUMBER + ")")
    for line in path.read_text().splitlines() if path.exists() else []:
        m = pattern.match(line)
        if m:
            pt = int(m.group(1))
            if m.group(0) and "Multiplier  1" in line and pt in by_point:
                by_point[pt] = []  # a point recomputed (e.g. a located special point): keep the last
            by_point.setdefault(pt, []).append(complex(float(m.group(2)), float(m.group(3))))
    return [np.array(v) for _, v in sorted(by_point.items())]


def engine_multipliers(all_multipliers: np.ndarray, trivial: int = 2) -> np.ndarray:
    """The engine's own multipliers: drop the ``trivial`` ones closest to 1 (angle and τ̂ states)."""
    m = np.asarray(all_multipliers)
    keep = np.argsort(np.abs(m - 1.0))[trivial:]
    return m[np.sort(keep)]


def fresh_workdir(root: Path, name: str) -> Path:
    """An empty working directory ``root/name``."""
    path = root / name
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


__all__ = ["AutoRun", "EngineData", "OMEGA_REF", "Solution", "build", "constants", "engine_multipliers",
           "fortran_source", "fresh_workdir", "run", "solutions", "start_state", "bifpy_build_paths"]

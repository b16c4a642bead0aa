"""Independent plain-numpy reference implementation of docs/model.md sections 1-5.

Written from ``docs/model.md`` alone (not from ``enginedyn.models`` / ``enginedyn.physics``), to check
the CasADi models against. Input is the plain dict of a *resolved* config, i.e. what
``enginedyn.load_config(...).to_dict()`` returns (all values in SI).

Everything here is scalar/array numpy; no automatic differentiation. The derivative of the
equivalent inertia ``I_E'(alpha)`` is derived analytically by hand:

    D(a)      = sqrt(1 - lam^2 sin^2 a)
    Lam(a)    = lam cos a / D
    Lam'(a)   = [-lam sin a * D - lam cos a * D'] / D^2,   D' = -lam^2 sin a cos a / D
              = -lam sin a (D^2 - lam^2 cos^2 a) / D^3
              = -lam (1 - lam^2) sin a / D^3
    I_E(a)    = I_c + m1 r^2 + I2 Lam^2 + M r^2 sin^2 a (1 + Lam)^2,        M = m2 + m_p
    I_E'(a)   = 2 I2 Lam Lam'
              + M r^2 [2 sin a cos a (1 + Lam)^2 + 2 sin^2 a (1 + Lam) Lam']
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

FOUR_PI = 4.0 * math.pi
TWO_PI = 2.0 * math.pi
DEFAULT_GRAVITY = 9.81


class ReferenceModel:
    """Rigid or flexible engine model per docs/model.md sections 1-5."""

    def __init__(self, config: Mapping[str, Any]):
        cfg = dict(config)
        self.kind = cfg.get("model", "rigid")
        if self.kind not in ("rigid", "flexible"):
            raise ValueError(f"reference model supports rigid/flexible only, got {self.kind!r}")
        self.inertia_mode = cfg.get("inertia", "exact")
        eng = cfg["engine"]

        # --- geometry and masses (docs/model.md section 1)
        self.r = float(eng["crank_radius"])
        self.l = float(eng["rod_length"])
        self.lam = self.r / self.l
        self.B = float(eng["bore"])
        self.m_p = float(eng["piston_mass"])
        m_r = float(eng["rod_mass"])
        l_G = float(eng["rod_cg_from_crankpin"])
        I_G = float(eng["rod_inertia_cg"])
        self.I_c = float(eng["crank_inertia"])
        self.I_V = float(eng.get("valvetrain_inertia", 0.0))
        self.c_d = float(eng.get("cylinder_damping", 0.0))
        self.m2 = (l_G / self.l) * m_r
        self.m1 = m_r - self.m2
        self.I2 = I_G - self.m1 * l_G**2 - self.m2 * (self.l - l_G) ** 2
        self.M = self.m2 + self.m_p
        self.I0 = self.I_c + self.m1 * self.r**2 + 0.5 * self.M * self.r**2
        self.eps = self.M * self.r**2 / (2.0 * self.I0)

        # --- thermodynamics (docs/model.md section 2)
        self.A = math.pi * self.B**2 / 4.0
        self.Vd = 2.0 * self.r * self.A
        self.rc = float(eng["compression_ratio"])
        self.k = float(eng.get("polytropic_index", 1.3))
        self.pa = float(eng.get("ambient_pressure", 1.0e5))
        self.Vc = self.Vd / (self.rc - 1.0)

        # --- layout (docs/model.md section 3)
        if "firing_angles_deg" in eng and eng["firing_angles_deg"] is not None:
            phi = np.radians(np.asarray(eng["firing_angles_deg"], dtype=float))
        else:
            order = [int(c) for c in eng["firing_order"]]
            n = len(order)
            phi = np.zeros(n)
            for kk, cyl in enumerate(order):  # kk = k - 1
                phi[cyl - 1] = kk * FOUR_PI / n
        self.phi = np.mod(phi, FOUR_PI)
        self.psi = np.mod(self.phi, TWO_PI)
        self.N = len(self.phi)

        # --- operating point
        op = cfg["operating_point"]
        self.p_eff = float(op["mean_effective_pressure"])
        mis = op.get("misfire")
        self.misfire = np.zeros(self.N) if mis is None else np.asarray(mis, dtype=float)
        if self.misfire.shape != (self.N,):
            raise ValueError("misfire: one level per cylinder expected")
        self.p3 = np.array([self.peak_pressure(self.p_eff * (1.0 - m)) for m in self.misfire])

        # --- load (docs/model.md section 4)
        load = cfg["load"]
        self.c_load = float(load.get("damping", 0.0))
        I_fly = float(load.get("flywheel_inertia", 0.0))
        if load.get("vehicle") is not None:
            v = load["vehicle"]
            n_t = float(v["gear_ratio"])
            n = n_t * float(v["final_drive"])
            rw = float(v["wheel_radius"])
            mass = float(v["mass"])
            g = float(v.get("gravity", DEFAULT_GRAVITY))
            self.beta0 = (rw / n) * mass * g * (float(v["rolling_resistance"]) + float(v.get("grade", 0.0)))
            self.gamma0 = float(v.get("driveline_damping", 0.0))
            self.delta0 = 0.5 * float(v["air_density"]) * float(v["frontal_area"]) * float(v["drag_coefficient"]) * (rw / n) ** 3
            self.I_L = (
                I_fly
                + float(v.get("transmission_inertia", 0.0))
                + float(v.get("driveshaft_inertia", 0.0)) / n_t**2
                + float(v.get("wheel_inertia", 0.0)) / n**2
                + mass * rw**2 / n**2
            )
        else:
            rt = load.get("resisting_torque") or {}
            self.beta0 = float(rt.get("constant", 0.0) or 0.0)
            self.gamma0 = float(rt.get("linear", 0.0) or 0.0)
            self.delta0 = float(rt.get("quadratic", 0.0) or 0.0)
            self.I_L = I_fly + float(rt.get("inertia", 0.0) or 0.0)

        # --- crankshaft (docs/model.md section 5, flexible)
        if self.kind == "flexible":
            cs = cfg.get("crankshaft") or {}
            self.k0 = float(cs["output_stiffness"])
            if cs.get("output_damping") is not None:
                self.c0 = float(cs["output_damping"])
            else:
                self.c0 = 2.0 * float(cs.get("output_damping_ratio", 0.0)) * math.sqrt(self.k0 * self.I0)
            if self.N > 1:
                self.k1 = float(cs["throw_stiffness"])
                if cs.get("throw_damping") is not None:
                    self.c1 = float(cs["throw_damping"])
                else:
                    self.c1 = 2.0 * float(cs.get("throw_damping_ratio", 0.0)) * math.sqrt(self.k1 * self.I0)
            else:
                self.k1 = float(cs.get("throw_stiffness", 0.0) or 0.0)
                self.c1 = 0.0
            self.nq = self.N + 1
            self.state_names = tuple(
                [f"theta_{j}" for j in range(1, self.N + 1)] + ["psi"] + [f"omega_{j}" for j in range(1, self.N + 1)] + ["omega_L"]
            )
        else:
            self.nq = 1
            self.state_names = ("theta", "omega")
        self.nx = 2 * self.nq

    # ------------------------------------------------------------------ kinematics (docs/model.md section 1)
    def _D(self, a):
        s = np.sin(a)
        return np.sqrt(1.0 - self.lam**2 * s**2)

    def Lam(self, a):
        return self.lam * np.cos(a) / self._D(a)

    def dLam(self, a):
        return -self.lam * (1.0 - self.lam**2) * np.sin(a) / self._D(a) ** 3

    def x_p(self, a):
        return self.r * np.cos(a) + self.l * self._D(a)

    def dx_p(self, a):
        return -self.r * np.sin(a) * (1.0 + self.Lam(a))

    def volume(self, a):
        return self.Vc + (self.r + self.l - self.x_p(a)) * self.A

    def I_E_exact(self, a):
        a = np.asarray(a, dtype=float)
        L = self.Lam(a)
        s = np.sin(a)
        return self.I_c + self.m1 * self.r**2 + self.I2 * L**2 + self.M * self.r**2 * s**2 * (1.0 + L) ** 2

    def dI_E_exact(self, a):
        a = np.asarray(a, dtype=float)
        L = self.Lam(a)
        dL = self.dLam(a)
        s, c = np.sin(a), np.cos(a)
        return 2.0 * self.I2 * L * dL + self.M * self.r**2 * (2.0 * s * c * (1.0 + L) ** 2 + 2.0 * s**2 * (1.0 + L) * dL)

    def I_E(self, a):
        if self.inertia_mode == "constant":
            return np.full(np.shape(a), self.I0) if np.ndim(a) else self.I0
        return self.I_E_exact(a)

    def dI_E(self, a):
        if self.inertia_mode == "constant":
            return np.zeros(np.shape(a)) if np.ndim(a) else 0.0
        return self.dI_E_exact(a)

    # ------------------------------------------------------------------ cycle (docs/model.md section 2)
    def peak_pressure(self, p_eff):
        k, rc = self.k, self.rc
        return self.pa * rc**k + p_eff * (rc - 1.0) * (k - 1.0) / (1.0 - rc ** (1.0 - k))

    def pressure(self, beta, p3):
        """Cylinder pressure at cycle angle ``beta`` (any real; reduced mod 4 pi)."""
        beta = np.mod(np.asarray(beta, dtype=float), FOUR_PI)
        V = self.volume(beta)  # V depends on beta mod 2 pi only
        p = np.full(beta.shape, self.pa)
        exp = beta < math.pi
        comp = beta >= 3.0 * math.pi
        p = np.where(exp, p3 * (self.Vc / V) ** self.k, p)
        p = np.where(comp, self.pa * ((self.Vc + self.Vd) / V) ** self.k, p)
        return p

    def single_torque(self, alpha, beta, p3):
        """M_D of one cylinder with crank angle ``alpha`` and cycle angle ``beta``."""
        F = (self.pressure(beta, p3) - self.pa) * self.A
        return -F * self.dx_p(alpha)

    def driving_torque(self, j, theta_j):
        """M_D,j for cylinder index j (0-based) at crank angle theta_j (cylinder-1 frame)."""
        alpha = theta_j - self.psi[j]
        beta = np.mod(theta_j - self.phi[j], FOUR_PI)
        return self.single_torque(alpha, beta, self.p3[j])

    # ------------------------------------------------------------------ load (docs/model.md section 4)
    def resisting_torque(self, w):
        return self.beta0 + self.gamma0 * w + self.delta0 * w * np.abs(w)

    # ------------------------------------------------------------------ equations (docs/model.md section 5)
    def rhs(self, t, x):
        x = np.asarray(x, dtype=float)
        if self.kind == "rigid":
            return self._rhs_rigid(x)
        return self._rhs_flexible(x)

    def _rhs_rigid(self, x):
        theta, w = float(x[0]), float(x[1])
        alpha = theta - self.psi
        I_tot = self.I_V + float(np.sum(self.I_E(alpha))) + self.I_L
        gyro = 0.5 * float(np.sum(self.dI_E(alpha))) * w**2
        MD = sum(float(self.driving_torque(j, theta)) for j in range(self.N))
        acc = (MD - self.resisting_torque(w) - gyro - (self.c_load + self.N * self.c_d) * w) / I_tot
        return np.array([w, acc])

    def _rhs_flexible(self, x):
        N = self.N
        th = x[:N]
        psi_L = x[N]
        w = x[N + 1 : 2 * N + 1]
        wL = x[2 * N + 1]
        alpha = th - self.psi
        inertia = self.I_E(alpha) + np.where(np.arange(N) == 0, self.I_V, 0.0)
        gyro = 0.5 * self.dI_E(alpha) * w**2
        MD = np.array([float(self.driving_torque(j, th[j])) for j in range(N)])
        elastic = np.zeros(N)
        for j in range(N):
            for i in (j - 1, j + 1):
                if 0 <= i < N:
                    elastic[j] += self.c1 * (w[j] - w[i]) + self.k1 * (th[j] - th[i])
        elastic[N - 1] += self.c0 * (w[N - 1] - wL) + self.k0 * (th[N - 1] - psi_L)
        acc = (MD - gyro - self.c_d * w - elastic) / inertia
        accL = (-self.resisting_torque(wL) - self.c0 * (wL - w[N - 1]) - self.c_load * wL - self.k0 * (psi_L - th[N - 1])) / self.I_L
        return np.concatenate([w, [wL], acc, [accL]])

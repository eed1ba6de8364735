"""Study 2 of issue 22 (spec 07 (3.5)-(3.7)): the heavy-duty CNG engine as a calibration model.

The engine is the operating-point model of :mod:`jturbo.engine.operating_point` with the Wiebe two-zone
SI cylinder (:class:`~jturbo.engine.wiebe_cylinder.SIWiebeTwoZone`, stoichiometric natural gas, throttle
open: the load is set by the wastegate), fitted compressor and turbine maps and a wastegate orifice.
Default geometry: IVECO Cursor 8 CNG (thesis Table 3.1: 6 cylinders, bore 115 mm, stroke 125 mm, CR 11;
conrod 0.22 m and the valve events assumed), the engine of ``tests/engine_point/engine_setup.py``.

Model controls (:data:`CONTROLS`): spark advance ``spark_deg`` [deg BTDC], EGR mass fraction ``egr`` [-],
wastegate opening ``wastegate`` [0...1], air excess ratio ``lambda`` [-]. Per-case parameters
(:data:`PARAMS`): engine speed [rpm] and the two exponents of the thermal-load factor. Outputs
(:data:`OUTPUTS`), per point: brake torque [N m], BSFC [g/kWh], thermal-load factor, peak burned-zone
temperature [K], fuel flow [kg/s], Woschni wall-heat power of one cylinder [W], boost and peak cylinder
pressure [bar], turbine-inlet temperature [K], IMEP [bar], turbo speed [rpm], and the largest residual of
the steady-state balances. Every output but the last is NaN where the steady state did not converge
(residual above :data:`BALANCE_TOL`), so the optimiser's line search rejects such points.

Thermal-load factor, spec 07 (3.6):

    TLF = m_f^alpha (T_max / 1000 K)^beta,    m_f = fuel flow of one cylinder [g/s],

with alpha, beta fitted (:func:`fit_tlf_exponents`) by least squares on
``ln Q_w = ln c + alpha ln m_f + beta ln(T_max / 1000 K)`` to the model's own Woschni wall-heat power
``Q_w = Q_wall,cycle N / 120`` [W per cylinder] over a sweep of spark advance, EGR and wastegate at the
study's speeds (the thesis fits the same form to its simulation's wall heat).

Base calibration (:func:`base_calibration`): per case the given spark advance and EGR, throttle open and
the wastegate opening that gives the case's brake torque (a vmapped sweep of openings, then a finer sweep
inside the bracket, linear interpolation: torque falls monotonically as the wastegate opens).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import jax.numpy as jnp
import numpy as np

from jturbo.engine.cylinder import Controls, EngineConfig
from jturbo.errors import JturboError
from jturbo.studies.served_model import ServedModel

CONTROLS = ("spark_deg", "egr", "wastegate", "lambda")
PARAMS = ("speed_rpm", "tlf_alpha", "tlf_beta")
OUTPUTS = ("torque_Nm", "bsfc_g_kWh", "tlf", "T_burned_max_K", "fuel_flow_kg_s", "wall_heat_W", "boost_bar",
           "p_max_bar", "T_turbine_in_K", "imep_bar", "turbo_rpm", "max_balance_residual")
#: a steady state whose largest balance residual exceeds this is "not converged" (outputs NaN)
BALANCE_TOL = 1e-8
#: the TLF-fit sweep (per study speed): spark advance [deg BTDC] x EGR [-] x wastegate opening [-]
TLF_SWEEP = (np.array([5.0, 15.0, 25.0, 35.0]), np.array([0.0, 0.1, 0.2]), np.array([0.1, 0.4, 0.8]))
#: wastegate sweeps of the base calibration (coarse over [0, 1], then fine inside the bracket)
WG_COARSE = np.linspace(0.0, 1.0, 21)
WG_FINE = 11


def outputs_of(model, u, p):
    """The :data:`OUTPUTS` vector (pure JAX) of the operating-point ``model`` at controls ``u`` (4,) and
    parameters ``p`` (3,) (module docstring)."""
    spark, egr, wg, lam = u[0], u[1], u[2], u[3]
    speed, alpha, beta = p[0], p[1], p[2]
    out = model.outputs(Controls(timing_deg=spark, egr_rate=egr, wastegate=wg, lambda_=lam), speed)
    n_cyl = model.engine.n_cylinders
    m_f = out["fuel_flow_kg_s"] / n_cyl * 1e3  # g/s per cylinder
    tmax = out["T_burned_max_K"]
    tlf = m_f ** alpha * (tmax / 1000.0) ** beta
    res = jnp.max(jnp.abs(out["residuals"]))
    ok = jnp.isfinite(res) & (res <= BALANCE_TOL)
    vals = [out["torque_Nm"], out["bsfc_g_kWh"], tlf, tmax, out["fuel_flow_kg_s"],
            out["wall_heat_J"] * speed / 120.0, out["boost_Pa"] / 1e5, out["p_max_Pa"] / 1e5,
            out["T_turbine_in_K"], out["imep_Pa"] / 1e5, out["turbo_rpm"]]
    vals = [jnp.where(ok, v, jnp.nan) for v in vals]
    return jnp.stack(vals + [res])


@dataclass(frozen=True)
class CNGEngineSpec:
    """The ``[engine]`` table of a bsfc_min study (defaults: Cursor 8 CNG, module docstring)."""

    bore_m: float = 0.115
    stroke_m: float = 0.125
    conrod_m: float = 0.22
    compression_ratio: float = 11.0
    n_cylinders: int = 6
    theta_ivc_deg: float = -150.0
    theta_evo_deg: float = 130.0
    gamma: float = 1.30
    lhv_J_kg: float = 47.0e6
    afr_stoich: float = 17.2
    wastegate_area_m2: float = 6e-4

    def config(self) -> EngineConfig:
        from jturbo.traces import EngineGeometry

        return EngineConfig(EngineGeometry(self.bore_m, self.stroke_m, self.conrod_m, self.compression_ratio),
                            int(self.n_cylinders), theta_ivc_deg=self.theta_ivc_deg, theta_evo_deg=self.theta_evo_deg,
                            gamma=self.gamma, lhv_J_kg=self.lhv_J_kg, afr_stoich=self.afr_stoich)


def operating_point_model(engine: CNGEngineSpec, compressor_fit, compressor_map, turbine_fit, turbine_map,
                          compressor_scaling, turbine_scaling):
    """The :class:`~jturbo.engine.operating_point.OperatingPointModel` of the CNG engine."""
    from jturbo.engine.air_path import AirPath, FittedCompressor, FittedTurbine, MapScaling
    from jturbo.engine.operating_point import OperatingPointModel
    from jturbo.engine.wiebe_cylinder import SIWiebeTwoZone

    return OperatingPointModel(engine.config(), SIWiebeTwoZone(),
                               FittedCompressor(compressor_fit, compressor_map, MapScaling(*compressor_scaling)),
                               FittedTurbine(turbine_fit, turbine_map, MapScaling(*turbine_scaling)),
                               AirPath(wg_area_m2=engine.wastegate_area_m2))


def served(model, batch: int) -> ServedModel:
    """The outputs of ``model`` compiled for ``batch`` points (:mod:`jturbo.studies.served_model`)."""
    return ServedModel(lambda u, p: outputs_of(model, u, p), len(CONTROLS), len(PARAMS), len(OUTPUTS), batch)


def _evaluate(sm: ServedModel, U: np.ndarray, P: np.ndarray) -> dict[str, np.ndarray]:
    """Outputs at many points, in chunks of the compiled batch."""
    rows = []
    for i in range(0, U.shape[0], sm.batch):
        rows.append(sm.value(U[i:i + sm.batch], P[i:i + sm.batch]))
    y = np.concatenate(rows)
    return {k: y[:, j] for j, k in enumerate(OUTPUTS)}


@dataclass(frozen=True)
class TLFFit:
    alpha: float
    beta: float
    log_c: float
    r2: float
    points: int
    rms_rel: float  #: rms of the relative error of c m_f^alpha T^beta against Q_w

    def as_dict(self) -> dict:
        return {"alpha": self.alpha, "beta": self.beta, "log_c": self.log_c, "r2": self.r2, "points": self.points,
                "rms_relative_error": self.rms_rel}


def fit_tlf_exponents(sm: ServedModel, n_cylinders: int, speeds, lam: float = 1.0) -> TLFFit:
    """Least-squares fit of alpha, beta of (3.6) to the model's wall-heat power (module docstring); the
    sweep points whose steady state did not converge are left out (at least 8 must remain)."""
    S, E, W, N = (a.ravel() for a in np.meshgrid(*TLF_SWEEP, np.unique(np.asarray(speeds, float)), indexing="ij"))
    U = np.stack([S, E, W, np.full(S.size, lam)], axis=1)
    P = np.stack([N, np.ones(S.size), np.ones(S.size)], axis=1)
    out = _evaluate(sm, U, P)
    m_f = out["fuel_flow_kg_s"] * 1e3 / n_cylinders
    T = out["T_burned_max_K"] / 1000.0
    Q = out["wall_heat_W"]
    ok = np.isfinite(m_f) & np.isfinite(T) & np.isfinite(Q) & (m_f > 0) & (Q > 0)
    if ok.sum() < 8:
        raise JturboError(f"TLF fit (3.6): only {int(ok.sum())} of {ok.size} sweep points have a steady state "
                          "(expected at least 8): the engine/maps cannot run the sweep")
    A = np.stack([np.ones(ok.sum()), np.log(m_f[ok]), np.log(T[ok])], axis=1)
    b = np.log(Q[ok])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    pred = A @ coef
    r2 = 1.0 - np.sum((b - pred) ** 2) / np.sum((b - b.mean()) ** 2)
    rel = np.exp(pred - b) - 1.0
    return TLFFit(float(coef[1]), float(coef[2]), float(coef[0]), float(r2), int(ok.sum()),
                  float(np.sqrt(np.mean(rel ** 2))))


@dataclass(frozen=True)
class BaseCalibration:
    controls: dict  #: name -> (n_cases,) array, every model control
    torque_Nm: np.ndarray  #: model torque at the base calibration
    target_Nm: np.ndarray


def base_calibration(sm: ServedModel, cases: list[Mapping], tlf: TLFFit) -> BaseCalibration:
    """Per case (``speed_rpm``, ``torque_Nm``, ``spark_deg``, ``egr``, ``lambda``): the wastegate opening
    that gives the torque (module docstring). A torque the engine cannot reach inside [0, 1] raises
    :class:`~jturbo.errors.JturboError` naming the case and the reachable range."""
    nc = len(cases)
    spark = np.array([c["spark_deg"] for c in cases], float)
    egr = np.array([c["egr"] for c in cases], float)
    lam = np.array([c["lambda"] for c in cases], float)
    speed = np.array([c["speed_rpm"] for c in cases], float)
    target = np.array([c["torque_Nm"] for c in cases], float)
    P1 = np.stack([speed, np.full(nc, tlf.alpha), np.full(nc, tlf.beta)], axis=1)

    def torque_at(wg_rows):  # wg_rows (nc, k) -> torque (nc, k)
        k = wg_rows.shape[1]
        U = np.stack([np.repeat(spark, k), np.repeat(egr, k), wg_rows.ravel(), np.repeat(lam, k)], axis=1)
        return _evaluate(sm, U, np.repeat(P1, k, axis=0))["torque_Nm"].reshape(nc, k)

    coarse = np.tile(WG_COARSE, (nc, 1))
    tq = torque_at(coarse)
    lo = np.empty(nc)
    hi = np.empty(nc)
    for i, c in enumerate(cases):
        row = tq[i]
        good = np.isfinite(row)
        if not good.any():
            raise JturboError(f"case '{c['name']}': no steady state at any wastegate opening (spark "
                              f"{spark[i]} deg, EGR {egr[i]}, {speed[i]} rpm)")
        tmax, tmin = np.nanmax(row), np.nanmin(row)
        if not tmin <= target[i] <= tmax:
            raise JturboError(f"case '{c['name']}': the torque {target[i]} N m is outside what the wastegate reaches "
                              f"at {speed[i]} rpm, spark {spark[i]} deg, EGR {egr[i]}: [{tmin:.1f}, {tmax:.1f}] N m")
        j = int(np.flatnonzero(good & (row >= target[i]))[-1])
        lo[i], hi[i] = WG_COARSE[j], WG_COARSE[min(j + 1, WG_COARSE.size - 1)]
    fine = np.linspace(lo, hi, WG_FINE, axis=1)
    tqf = torque_at(fine)
    wg = np.empty(nc)
    for i in range(nc):
        good = np.isfinite(tqf[i])
        wg[i] = float(np.interp(target[i], tqf[i][good][::-1], fine[i][good][::-1]))
    final = _evaluate(sm, np.stack([spark, egr, wg, lam], axis=1), P1)["torque_Nm"]
    return BaseCalibration({"spark_deg": spark, "egr": egr, "wastegate": wg, "lambda": lam}, final, target)

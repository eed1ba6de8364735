"""Steady operating point of a turbocharged engine as one differentiable root problem (issue 21, spec 06 §6.1).

Unknowns (solved in logarithms, so they stay positive): turbo speed N_tc [rpm], boost (intake-manifold)
pressure p_im [Pa], exhaust-manifold pressure p_em [Pa], T_IVC [K], residual fraction x_r [-]. For given
unknowns, controls (:class:`~jturbo.engine.cylinder.Controls`) and engine speed N [rpm] the loop is explicit:

1. trapped charge ``m_IVC = p_im V_IVC / (R T_IVC)``, fresh charge ``m_f = (1 - x_r) m_IVC``, charge flow
   ``W_ch = n_cyl m_f N / 120``; EGR ``W_egr = EGR W_ch`` (high-pressure loop, taken before the turbine);
   air ``W_air = (1 - EGR) W_ch`` (premixed SI: times ``lambda AFR/(1 + lambda AFR)``, the rest is fuel);
2. compressor at ``p_c = p_im + dp_ic(W_air)`` and speed N_tc (:class:`~jturbo.engine.air_path.FittedCompressor`)
   -> residual 1 (its map: Model II pressure ratio / Model I flow), eta_c, T_c, P_c; intercooler -> T_ic;
3. cylinder model IVC -> EVO (:mod:`jturbo.engine.cylinder`), ideal open-valve cycle
   (:mod:`jturbo.engine.open_cycle`) with the fresh-charge temperature T_f (first-law mix of intercooled air
   and cooled EGR at the blow-down temperature) -> T_IVC', x_r' (residuals 4, 5: ``T_IVC'/T_IVC - 1``,
   ``x_r'/x_r - 1``) and the turbine-inlet temperature T_bd;
4. turbine + wastegate in parallel from p_em to the after-treatment pressure: residual 2
   ``(W_t + W_wg) / (W_ch + W_fuel,injected - W_egr) - 1`` (mass), residual 3 ``eta_m P_t / P_c - 1`` (shaft).

The root ``r(y; controls, N) = 0`` is solved by damped Newton with a backtracking (Armijo) line search,
:func:`jturbo.engine.newton.newton_root` (optimistix's Dogleg/Newton compile 3-8x slower around this loop,
docs/notes/engine_point.md; its Jacobian by :meth:`OperatingPointModel.jacobian`, the closed cycle differentiated
along the three unknowns it depends on only), from a physically based start (:func:`initial_guess`: a scan of boost and exhaust pressure with the turbo speed
from the compressor map, picking the pair that best closes the turbine mass and shaft-power balances);
derivatives of the solution w.r.t. controls and speed come from the implicit function theorem
(:func:`jax.lax.custom_root`, no differentiation through the iterations). :meth:`OperatingPointModel.solve`
is one jit-compiled, vmapped call over any number of points; a point counts as converged when every
residual is finite and below ``tol`` in magnitude. An unconverged point is flagged with the
largest residual and what it means, and its outputs are NaN in the result arrays (``None`` in JSON).

Brake quantities: ``IMEP = (W_closed + W_open)/V_d``, FMEP Chen-Flynn (:mod:`jturbo.engine.friction`),
``torque = (IMEP - FMEP) V_d n_cyl / (4 pi)``, ``BSFC = W_fuel / P_b`` [g/kWh]. Thermal-load factor (spec 07
(3.6)) ``TLF = (W_fuel per cylinder [g/s])^alpha (T_b,max / 1000 K)^beta``, alpha = 0.8 (the Woschni
h ~ (p w)^0.8 ~ mass-flow^0.8 dependence) and beta = 1 (dT ~ T_max) by default.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo import padding, thermo
from jturbo.combustion import geometry as geo
from jturbo.engine.air_path import AirPath, FittedCompressor, FittedTurbine, outside_description
from jturbo.engine.cylinder import Controls, EngineConfig, IVCState
from jturbo.engine.friction import ChenFlynn
from jturbo.engine.newton import newton_root
from jturbo.engine.open_cycle import open_cycle
from jturbo.errors import JturboError

#: names of the unknowns and of the residuals, in order
UNKNOWNS = ("turbo_rpm", "p_boost_Pa", "p_exhaust_Pa", "T_ivc_K", "residual_fraction")
RESIDUALS = ("compressor map", "turbine mass flow", "shaft power", "T_IVC", "residual fraction")
#: default convergence threshold on every (relative) residual
TOL = 1e-10
#: candidates of the start scan: boost pressure / ambient, exhaust / boost pressure
GUESS_BOOST = np.geomspace(1.02, 4.0, 14)
GUESS_EXHAUST = np.geomspace(0.85, 2.6, 12)


class TLF(NamedTuple):
    alpha: float = 0.8
    beta: float = 1.0


class OperatingPointModel:
    """Engine + cylinder model + compressor + turbine + air path; :meth:`solve` gives steady states."""

    def __init__(self, engine: EngineConfig, cylinder, compressor: FittedCompressor, turbine: FittedTurbine,
                 air: AirPath = AirPath(), friction: ChenFlynn = ChenFlynn(), tlf: TLF = TLF(), tol: float = TOL,
                 max_steps: int = 50):
        if not isinstance(compressor, FittedCompressor):
            raise JturboError("compressor must be a FittedCompressor (jturbo.engine.air_path)")
        if not isinstance(turbine, FittedTurbine):
            raise JturboError("turbine must be a FittedTurbine (jturbo.engine.air_path)")
        self.engine, self.cylinder, self.compressor, self.turbine = engine, cylinder, compressor, turbine
        self.air, self.friction, self.tlf, self.tol, self.max_steps = air, friction, tlf, tol, max_steps
        self.V_ivc = float(geo.volume(engine.theta_ivc_deg, engine.geometry))
        self._outputs = jax.jit(jax.vmap(self.outputs, in_axes=(0, 0, None)))

    # ---- the loop ------------------------------------------------------------------------------------
    def scalings(self):
        """(compressor, turbine) :class:`~jturbo.engine.air_path.MapScaling` stored in the components."""
        return self.compressor.scaling, self.turbine.scaling

    def evaluate(self, y, controls: Controls, speed_rpm, scalings=None, cylinder_result=None):
        """(residuals (5,), outputs dict) at log-unknowns ``y`` (module docstring); ``scalings`` (compressor,
        turbine) map scale factors, default :meth:`scalings` (pass them as arrays to tune or differentiate);
        ``cylinder_result``: the closed cycle at these p_im, T_IVC, x_r if already computed (the start scan)."""
        sc_c, sc_t = self.scalings() if scalings is None else scalings
        e, air = self.engine, self.air
        N_tc, p_im, p_em, T_ivc, x_r = (jnp.exp(y[i]) for i in range(5))
        egr = controls.egr_rate
        m_ivc = p_im * self.V_ivc / (e.R * T_ivc)
        m_f = (1.0 - x_r) * m_ivc
        per_s = e.n_cylinders * speed_rpm / 120.0
        W_ch = m_f * per_s
        W_egr = egr * W_ch
        ivc = IVCState(p_im, T_ivc, x_r, egr)
        cyl = self.cylinder(e, ivc, controls, speed_rpm) if cylinder_result is None else cylinder_result
        if self.cylinder.fuel_in_charge:
            afr = controls.lambda_ * e.afr_stoich
            W_air = (1.0 - egr) * W_ch * afr / (1.0 + afr)
            W_exh = W_ch
        else:
            W_air = (1.0 - egr) * W_ch
            W_exh = W_ch + cyl.fuel_kg * per_s
        W_fuel = cyl.fuel_kg * per_s
        p_c = p_im + air.intercooler_loss(W_air, p_im)
        r_c, eta_c, T_c, P_c, code_c = self.compressor(W_air, air.p_amb_Pa, air.T_amb_K, p_c, N_tc, sc_c)
        T_ic = air.intercooler_temperature(T_c)
        # blow-down temperature does not depend on the fresh-charge temperature: one pass for T_bd, one for the rest
        T_bd = open_cycle(e, cyl, p_im, T_ic, p_em).T_blowdown_K
        T_egr = air.egr_cooler(T_bd)
        cpa, cpe = thermo.AIR.cp, thermo.EXHAUST.cp
        fresh = (1.0 - egr) * cpa
        T_f = (fresh * T_ic + egr * cpe * T_egr) / (fresh + egr * cpe)
        oc = open_cycle(e, cyl, p_im, T_f, p_em)
        W_turb = W_exh - W_egr
        p_to = air.turbine_outlet_pressure(W_turb, T_bd)
        W_t, eta_t, T_t, P_t, code_t = self.turbine(p_em, T_bd, p_to, N_tc, controls.vgt, sc_t)
        W_wg = air.wastegate(p_em, T_bd, p_to, controls.wastegate)
        r = jnp.stack([r_c, (W_t + W_wg) / W_turb - 1.0, air.eta_mech * P_t / P_c - 1.0,
                       oc.T_ivc_K / T_ivc - 1.0, oc.residual_fraction / x_r - 1.0])
        vd = e.displacement_m3
        w_ind = cyl.work_J + oc.work_J
        fmep = self.friction.fmep(cyl.p_max_Pa, geo.mean_piston_speed(e.geometry, speed_rpm))
        imep = w_ind / vd
        torque = (imep - fmep) * vd * e.n_cylinders / (4.0 * jnp.pi)
        P_b = torque * speed_rpm * jnp.pi / 30.0
        W_down = W_t + W_wg
        T_out_mix = (W_t * T_t + W_wg * T_bd) / W_down
        tlf = (W_fuel / e.n_cylinders * 1e3) ** self.tlf.alpha * (cyl.T_burned_max_K / 1000.0) ** self.tlf.beta
        out = dict(
            turbo_rpm=N_tc, boost_Pa=p_im, p_compressor_out_Pa=p_c, p_exhaust_Pa=p_em, p_turbine_out_Pa=p_to,
            T_ivc_K=T_ivc, residual_fraction=x_r, air_flow_kg_s=W_air, fuel_flow_kg_s=W_fuel, egr_flow_kg_s=W_egr,
            charge_flow_kg_s=W_ch, turbine_flow_kg_s=W_t, wastegate_flow_kg_s=W_wg, exhaust_flow_kg_s=W_turb,
            compressor_flow_map_kg_s=W_air, eta_c=eta_c, eta_t=eta_t, T_compressor_out_K=T_c, T_intake_K=T_f,
            T_intercooler_out_K=T_ic, T_turbine_in_K=T_bd, T_turbine_out_K=T_out_mix, T_turbine_exit_K=T_t,
            P_compressor_W=P_c, P_turbine_W=P_t, imep_Pa=imep, fmep_Pa=fmep, torque_Nm=torque, brake_power_W=P_b,
            bsfc_g_kWh=W_fuel / P_b * 3.6e9, p_max_Pa=cyl.p_max_Pa, T_max_K=cyl.T_max_K,
            T_burned_max_K=cyl.T_burned_max_K, tlf=tlf, lambda_=W_air / (W_fuel * e.afr_stoich),
            volumetric_efficiency=oc.volumetric_efficiency, wall_heat_J=cyl.wall_heat_J,
            compressor_code=code_c, turbine_code=code_t)
        return r, out

    def residuals(self, y, args):
        controls, speed, scalings = args
        return self.evaluate(y, controls, speed, scalings)[0]

    #: indices of the unknowns the cylinder model depends on (p_im, T_IVC, x_r); turbo speed and exhaust
    #: pressure enter only after the closed cycle
    CYLINDER_UNKNOWNS = (1, 3, 4)
    OTHER_UNKNOWNS = (0, 2)

    def jacobian(self, y, controls, speed_rpm, scalings=None):
        """d residuals / d y (5 x 5) for the Newton iterations, with the closed cycle differentiated along the
        three unknowns it depends on only: columns (p_im, T_IVC, x_r) by forward mode through the whole loop
        (the cycle's primal and three tangents), columns (N_tc, p_em) by forward mode with the cycle's result
        held (it does not depend on them). The same matrix as ``jax.jacfwd(residuals)``, about a third less
        cylinder work (the cycle dominates the cost of a residual)."""
        ic, io = jnp.asarray(self.CYLINDER_UNKNOWNS), jnp.asarray(self.OTHER_UNKNOWNS)

        def through_cylinder(z):
            yy = y.at[ic].set(z)
            e = self.engine
            p_im, T_ivc, x_r = jnp.exp(yy[1]), jnp.exp(yy[3]), jnp.exp(yy[4])
            cyl = self.cylinder(e, IVCState(p_im, T_ivc, x_r, controls.egr_rate), controls, speed_rpm)
            cyl = jax.tree_util.tree_map(jnp.asarray, cyl)
            return self.evaluate(yy, controls, speed_rpm, scalings, cylinder_result=cyl)[0], cyl

        J_c, cyl = jax.jacfwd(through_cylinder, has_aux=True)(y[ic])
        J_o = jax.jacfwd(lambda w: self.evaluate(y.at[io].set(w), controls, speed_rpm, scalings,
                                                 cylinder_result=cyl)[0])(y[io])
        return jnp.zeros((5, 5), y.dtype).at[:, ic].set(J_c).at[:, io].set(J_o)

    # ---- start ---------------------------------------------------------------------------------------
    def _turbo_speed_for(self, W_air, p_c, T_amb, p_amb, sc):
        """Turbo speed [rpm] at which the compressor map passes W_air at p_c (monotone scan + interpolation)."""
        c = self.compressor
        sp = c.ranges[0]
        th = T_amb / c.T_ref
        grid = jnp.asarray(np.linspace(0.25 * sp[0], 1.5 * sp[-1], 40)) * c.rpm_per_unit * sc.speed * jnp.sqrt(th)
        Pi = p_c / p_amb
        if c.direction == "II":
            pr = jax.vmap(lambda n: c.pressure_ratio(W_air, p_amb, T_amb, n, sc))(grid)
            return jnp.interp(Pi, jax.lax.cummax(pr), grid)
        w = jax.vmap(lambda n: c.mass_flow(Pi, p_amb, T_amb, n, sc))(grid)
        return jnp.interp(W_air, jax.lax.cummax(w), grid)

    def initial_guess(self, controls: Controls, speed_rpm, scalings=None):
        """Log-unknowns of the start (module docstring): scan boost x exhaust pressure, turbo speed from the
        compressor map, T_IVC = T_coolant + 25 K, x_r = 0.03; keep the pair with the smallest sum of squared
        turbine-mass and shaft residuals."""
        air = self.air
        T0, xr0 = air.T_coolant_K + 25.0, 0.03
        scalings = self.scalings() if scalings is None else scalings

        def per_boost(pb_ratio):
            p_im = air.p_amb_Pa * pb_ratio
            W_air = (1.0 - controls.egr_rate) * p_im * self.V_ivc / (self.engine.R * T0) * (1 - xr0) \
                * self.engine.n_cylinders * speed_rpm / 120.0
            p_c = p_im + air.intercooler_loss(W_air, p_im)
            N = self._turbo_speed_for(W_air, p_c, air.T_amb_K, air.p_amb_Pa, scalings[0])
            # the closed cycle does not depend on the exhaust pressure: once per boost candidate
            cyl = self.cylinder(self.engine, IVCState(p_im, jnp.asarray(T0), jnp.asarray(xr0), controls.egr_rate),
                                controls, speed_rpm)

            def per_exhaust(pe_ratio):
                y = jnp.log(jnp.stack([N, p_im, p_im * pe_ratio, jnp.asarray(T0), jnp.asarray(xr0)]))
                r = self.evaluate(y, controls, speed_rpm, scalings, cylinder_result=cyl)[0]
                cost = r[1] ** 2 + r[2] ** 2 + r[0] ** 2
                return jnp.where(jnp.isfinite(cost), cost, jnp.inf), y

            return jax.vmap(per_exhaust)(jnp.asarray(GUESS_EXHAUST))

        cost, ys = jax.vmap(per_boost)(jnp.asarray(GUESS_BOOST))
        return ys.reshape(-1, 5)[jnp.argmin(cost.ravel())]

    # ---- solve ---------------------------------------------------------------------------------------
    def solve_one(self, controls: Controls, speed_rpm, scalings=None):
        """Log-unknowns of one point (traceable, vmappable, differentiable)."""
        y0 = jax.lax.stop_gradient(self.initial_guess(controls, speed_rpm, scalings))
        return newton_root(lambda y: self.residuals(y, (controls, speed_rpm, scalings)), y0, tol=0.01 * self.tol,
                           max_iter=self.max_steps, jac=lambda y: self.jacobian(y, controls, speed_rpm, scalings))

    def outputs(self, controls: Controls, speed_rpm, scalings=None):
        """Outputs dict of the solved point (differentiable w.r.t. controls and speed, implicit function
        theorem through the solve) plus ``residuals``."""
        y = self.solve_one(controls, speed_rpm, scalings)
        r, out = self.evaluate(y, controls, speed_rpm, scalings)
        out["residuals"] = r
        return out

    def solve(self, controls: Controls, speed_rpm, *, scalings=None, pad_to: int | None = None) -> "OperatingPoints":
        """Solve every point (controls' leaves and ``speed_rpm`` broadcast to one batch shape) in one
        compiled vmapped call; returns :class:`OperatingPoints`. ``scalings``: (compressor, turbine)
        :class:`~jturbo.engine.air_path.MapScaling` instead of the components' (no recompilation);
        ``pad_to``: pad the batch to this many points (repeating the last) so that batches of different
        sizes share one compiled program."""
        speed = np.asarray(speed_rpm, float)
        leaves = [np.asarray(v, float) for v in controls]
        shape = np.broadcast_shapes(speed.shape, *(v.shape for v in leaves))
        if np.any(~np.isfinite(speed)) or np.any(speed <= 0):
            raise JturboError(f"engine speed must be positive and finite, got {speed.ravel()[~(speed.ravel() > 0)][:3]} rpm")
        for name, v in zip(Controls._fields, leaves):
            if not np.all(np.isfinite(v)):
                raise JturboError(f"control {name} is not finite")
        for name, lo, hi in (("egr_rate", 0.0, 0.9), ("wastegate", 0.0, 1.0), ("vgt", 0.0, 1.0)):
            v = np.asarray(getattr(controls, name), float)
            if np.any((v < lo) | (v > hi)):
                raise JturboError(f"control {name} must lie in [{lo}, {hi}], got {v.ravel()[(v.ravel() < lo) | (v.ravel() > hi)][0]}")
        if not self.cylinder.fuel_in_charge and np.any(np.asarray(controls.fuel_mg) <= 0):
            raise JturboError("fuel_mg must be positive for an injected-fuel (diesel) cylinder model")
        n = int(np.prod(shape)) if shape else 1
        m = max(n, pad_to or n)

        def flat(v):
            v = np.broadcast_to(v, shape).reshape(n)
            return jnp.asarray(padding.pad_to(v, m))

        sc = self.scalings() if scalings is None else scalings
        sc = tuple(type(s)(*(jnp.asarray(x, float) for x in s)) for s in sc)
        out = self._outputs(Controls(*(flat(v) for v in leaves)), flat(speed), sc)
        return OperatingPoints.from_outputs({k: np.asarray(v)[:n] for k, v in out.items()}, shape, self.tol)


class OperatingPoints:
    """Solved points: ``values[name]`` arrays of the batch shape (NaN where not converged), ``converged``,
    ``reason`` (str per point, '' when converged), ``compressor_extrapolated`` / ``turbine_extrapolated``
    (bool) with ``compressor_where`` / ``turbine_where`` texts, ``max_balance_residual``."""

    def __init__(self, values, converged, reason, raw):
        self.values, self.converged, self.reason, self.raw = values, converged, reason, raw

    @classmethod
    def from_outputs(cls, out: dict, shape, tol) -> "OperatingPoints":
        res = out.pop("residuals")
        finite = np.all(np.isfinite(res), axis=-1) & np.all(
            np.stack([np.isfinite(v) for k, v in out.items() if np.ndim(v) == 1], -1), axis=-1)
        small = np.all(np.abs(np.where(np.isfinite(res), res, np.inf)) <= tol, axis=-1)
        conv = finite & small
        reasons = []
        for i in range(res.shape[0]):
            if conv[i]:
                reasons.append("")
                continue
            if not finite[i]:
                reasons.append("non-finite model values at the last iterate (the point lies outside what the "
                               "models can evaluate)")
                continue
            j = int(np.argmax(np.abs(res[i])))
            why = f"no steady state: the {RESIDUALS[j]} balance did not close (relative residual {res[i, j]:.3g})"
            if j == 2 and res[i, j] < 0:
                why += ": the turbine cannot drive the compressor"
            if j == 0:
                why += "; the compressor map has no such operating point"
            where_c = outside_description(int(out["compressor_code"][i]), "compressor")
            where_t = outside_description(int(out["turbine_code"][i]), "turbine")
            if where_c:
                why += f"; compressor map: {where_c}"
            if where_t:
                why += f"; turbine map: {where_t}"
            reasons.append(why)
        raw = {k: v.reshape(shape + np.shape(v)[1:]) for k, v in out.items()}
        raw["residuals"] = res.reshape(shape + (5,))
        values = {k: np.where(conv.reshape(shape + (1,) * (np.ndim(v) - len(shape))), v, np.nan)
                  for k, v in raw.items() if not k.endswith("_code")}
        values["max_balance_residual"] = np.max(np.abs(res), axis=-1).reshape(shape)
        obj = cls(values, conv.reshape(shape), np.asarray(reasons, dtype=object).reshape(shape), raw)
        obj.compressor_code = out["compressor_code"].reshape(shape).astype(int)
        obj.turbine_code = out["turbine_code"].reshape(shape).astype(int)
        return obj

    @property
    def compressor_extrapolated(self):
        return self.compressor_code != 0

    @property
    def turbine_extrapolated(self):
        return self.turbine_code != 0

    def where(self, kind: str, index) -> str:
        code = self.compressor_code if kind == "compressor" else self.turbine_code
        return outside_description(int(code[index]), kind)

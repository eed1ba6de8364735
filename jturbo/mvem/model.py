"""Assemble MVEM components by name into one ODE right-hand side; integrate it with diffrax.

A :class:`Model` is a static description (hashable, no arrays):

- ``volumes``: :class:`Volume` (name, gas ``"air"``/``"exhaust"``, isothermal flag); the volume size
  [m^3] is a parameter ``params["volumes"][name]``;
- ``boundaries``: names of fixed-state nodes (``params["boundaries"][name] = {"p", "T"}``, e.g.
  ``ambient``);
- ``links``: :class:`Link` (name, kind, upstream node, downstream node, options); ``kind`` is a name
  in :data:`LINK_KINDS` (``incompressible``, ``compressible``, ``throttle``, ``intercooler``,
  ``wastegate``, ``compressor``, ``turbine``, ``engine``), its parameters ``params["links"][name]``;
- ``shafts``: :class:`Shaft` (name, compressor link, turbine link) with ``params["shafts"][name] =
  {"J", "xi"}`` (inertia [kg m^2], viscous friction [N m s]);
- ``lags``: :class:`Lag` first-order actuators (state = position, input = command, ``tau`` [s]).

State vector ``y`` (flat, scaled): ``[p_i / P_SCALE, T_i / T_SCALE, omega_j / OMEGA_SCALE, lag_k]``
(:data:`P_SCALE` = 1e5 Pa, :data:`T_SCALE` = 1e3 K, :data:`OMEGA_SCALE` = 1e4 rad/s) so that a
single rtol/atol and the root solver see unit-order numbers. Inputs ``u`` are a vector ordered as
``model.inputs`` (e.g. throttle_deg, wastegate, speed_rpm, lambda), constant or linearly interpolated
in time. Each link returns the mass flow leaving its upstream node and entering its downstream node
and the enthalpy flows that go with them (upwind temperature, the gas of the link), plus the shaft
power it delivers; volumes sum them into (M.1) of :mod:`jturbo.mvem.components`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from jturbo.errors import JturboError
from jturbo.mvem import components as C
from jturbo.mvem import turbo as TB

P_SCALE = 1e5
T_SCALE = 1e3
OMEGA_SCALE = 1e4


class ModelError(JturboError, ValueError):
    """A model description or its parameters are malformed (unknown component, missing quantity, ...)."""


@dataclass(frozen=True)
class Volume:
    name: str
    gas: str = "air"
    isothermal: bool = False


@dataclass(frozen=True)
class Link:
    name: str
    kind: str
    up: str
    down: str
    options: tuple = ()  # (key, value) pairs, static (e.g. ("efficiency", "bounded"))

    def option(self, key, default=None):
        return dict(self.options).get(key, default)


@dataclass(frozen=True)
class Shaft:
    name: str
    compressor: str
    turbine: str


@dataclass(frozen=True)
class Lag:
    name: str
    command: str  # input name
    tau_param: str = "tau"


@dataclass(frozen=True)
class Model:
    """Static MVEM description (see module docstring). ``turbo_models``: static compressor/turbine
    callables by link name for ``kind="fitted"`` links (:class:`jturbo.mvem.turbo.FittedCompressor`)."""

    name: str
    volumes: tuple
    links: tuple
    boundaries: tuple = ("ambient",)
    shafts: tuple = ()
    lags: tuple = ()
    inputs: tuple = ("throttle_deg", "wastegate", "speed_rpm", "lambda")
    outputs: tuple = ()  # (output name, ("volume"|"link"|"shaft", name, key)) pairs
    turbo_models: tuple = field(default=(), compare=False, hash=False)
    #: identities of the ``turbo_models`` objects: two models that differ only in their fitted maps are
    #: different keys of the compiled-function caches (the fits hold arrays, so they are not hashable)
    turbo_ids: tuple = field(init=False, default=(), repr=False)

    def __post_init__(self):
        object.__setattr__(self, "turbo_ids", tuple((n, id(m)) for n, m in self.turbo_models))
        names = [v.name for v in self.volumes]
        nodes = set(names) | set(self.boundaries)
        if len(set(names)) != len(names):
            raise ModelError(f"model '{self.name}': duplicate volume names {names}")
        for link in self.links:
            if link.kind not in LINK_KINDS:
                raise ModelError(f"model '{self.name}', link '{link.name}': unknown component kind "
                                 f"'{link.kind}' (expected one of {', '.join(sorted(LINK_KINDS))})")
            for end in (link.up, link.down):
                if end not in nodes:
                    raise ModelError(f"model '{self.name}', link '{link.name}': unknown node '{end}' "
                                     f"(volumes: {', '.join(names)}; boundaries: {', '.join(self.boundaries)})")
        link_names = {lk.name for lk in self.links}
        for s in self.shafts:
            for ln in (s.compressor, s.turbine):
                if ln not in link_names:
                    raise ModelError(f"model '{self.name}', shaft '{s.name}': unknown link '{ln}'")
        for lag in self.lags:
            if lag.command not in self.inputs:
                raise ModelError(f"model '{self.name}', lag '{lag.name}': unknown input '{lag.command}'")
        for v in self.volumes:
            if v.gas not in ("air", "exhaust"):
                raise ModelError(f"model '{self.name}', volume '{v.name}': gas must be 'air' or 'exhaust', got '{v.gas}'")

    # ---- layout ------------------------------------------------------------------------------
    @property
    def n_volumes(self) -> int:
        return len(self.volumes)

    @property
    def n_states(self) -> int:
        return 2 * self.n_volumes + len(self.shafts) + len(self.lags)

    def volume_index(self, name: str) -> int:
        for i, v in enumerate(self.volumes):
            if v.name == name:
                return i
        raise ModelError(f"model '{self.name}' has no volume '{name}'")

    def shaft_index(self, name: str) -> int:
        return [s.name for s in self.shafts].index(name)

    def lag_index(self, name: str) -> int:
        for i, lag in enumerate(self.lags):
            if lag.name == name:
                return i
        raise ModelError(f"model '{self.name}' has no actuator '{name}'")

    def input_index(self, name: str) -> int:
        if name not in self.inputs:
            raise ModelError(f"model '{self.name}' has no input '{name}' (inputs: {', '.join(self.inputs)})")
        return self.inputs.index(name)

    def turbo_model(self, link_name: str):
        return dict(self.turbo_models)[link_name]

    def state_names(self) -> list[str]:
        v = [x.name for x in self.volumes]
        return ([f"p_{n}_Pa" for n in v] + [f"T_{n}_K" for n in v]
                + [f"omega_{s.name}_rad_s" for s in self.shafts] + [f"{lag.name}_position" for lag in self.lags])

    def scales(self):
        nv = self.n_volumes
        return jnp.concatenate([jnp.full(nv, P_SCALE), jnp.full(nv, T_SCALE),
                                jnp.full(len(self.shafts), OMEGA_SCALE), jnp.ones(len(self.lags))])

    def pack(self, p, T, omega=(), lag=()):
        """Scaled state vector from physical p [Pa], T [K], omega [rad/s], lag positions."""
        parts = [jnp.asarray(p, float) / P_SCALE, jnp.asarray(T, float) / T_SCALE,
                 jnp.asarray(omega, float).reshape(-1) / OMEGA_SCALE, jnp.asarray(lag, float).reshape(-1)]
        return jnp.concatenate(parts)

    def unpack(self, y):
        """(p [Pa], T [K], omega [rad/s], lag) from a scaled state vector."""
        nv, ns = self.n_volumes, len(self.shafts)
        return (y[:nv] * P_SCALE, y[nv:2 * nv] * T_SCALE, y[2 * nv:2 * nv + ns] * OMEGA_SCALE,
                y[2 * nv + ns:])


# ---- link kinds ----------------------------------------------------------------------------------------
class Node(NamedTuple):
    p: jax.Array
    T: jax.Array


class LinkOut(NamedTuple):
    W_up: jax.Array  # mass flow leaving the upstream node [kg/s]
    H_up: jax.Array  # enthalpy flow leaving the upstream node [W]
    W_dn: jax.Array  # mass flow entering the downstream node [kg/s]
    H_dn: jax.Array  # enthalpy flow entering the downstream node [W]
    power: jax.Array  # power delivered to its shaft [W] (turbine > 0, compressor < 0)
    extra: dict


def _gas(params, name):
    g = params["gas"][name]
    return g["R"], g["cp"]


def _upwind(W, T_up, T_dn):
    return jnp.where(W >= 0.0, T_up, T_dn)


def _passive(W, up, dn, cp, extra=None, T_into_dn=None):
    T_fwd = up.T if T_into_dn is None else T_into_dn
    H = W * cp * jnp.where(W >= 0.0, T_fwd, dn.T)
    H_up = W * cp * _upwind(W, up.T, dn.T)
    return LinkOut(W, H_up, W, H, jnp.zeros_like(W), extra or {})


def link_incompressible(link, params, lp, up, dn, ctx):
    """(M.3): ``lp = {"H", "p_lin"}``; gas option (default air)."""
    R, cp = _gas(params, link.option("gas", "air"))
    W = C.incompressible_flow(up.p, up.T, dn.p, dn.T, lp["H"], lp["p_lin"])
    return _passive(W, up, dn, cp, {"W": W})


def link_compressible(link, params, lp, up, dn, ctx):
    """(M.2) with a fixed effective area: ``lp = {"CdA", "delta"}``."""
    R, cp = _gas(params, link.option("gas", "air"))
    k = cp / (cp - R)
    W = C.compressible_flow(up.p, up.T, dn.p, dn.T, lp["CdA"], R, k, lp["delta"])
    return _passive(W, up, dn, cp, {"W": W})


def link_throttle(link, params, lp, up, dn, ctx):
    """(M.2) with area (M.4) from the input ``throttle_deg``: ``lp = {"a0", "a1", "a2", "delta"}``."""
    R, cp = _gas(params, "air")
    k = cp / (cp - R)
    A = C.throttle_area(ctx["u"]["throttle_deg"], lp["a0"], lp["a1"], lp["a2"])
    W = C.compressible_flow(up.p, up.T, dn.p, dn.T, A, R, k, lp["delta"])
    return _passive(W, up, dn, cp, {"W": W, "area": A})


def link_intercooler(link, params, lp, up, dn, ctx):
    """(M.3) pressure loss and (M.5) cooling of the forward flow: ``lp = {"H", "p_lin", "c1", "c2", "c3"}``
    (VEP4 effectiveness fit) or ``{"H", "p_lin", "eps"}`` (option ``effectiveness="constant"``); coolant
    at the ambient boundary temperature."""
    R, cp = _gas(params, "air")
    W = C.incompressible_flow(up.p, up.T, dn.p, dn.T, lp["H"], lp["p_lin"])
    T_cool = params["boundaries"]["ambient"]["T"]
    if link.option("effectiveness", "fit") == "constant":
        eps = lp["eps"]
    else:
        eps = C.vep4_intercooler_effectiveness(up.T, T_cool, jnp.abs(W), lp["c1"], lp["c2"], lp["c3"])
    eps = C.bounded_effectiveness(eps)
    T_out = C.intercooler_outlet_temperature(up.T, T_cool, eps)
    return _passive(W, up, dn, cp, {"W": W, "T_out": T_out, "eps": eps}, T_into_dn=T_out)


def link_wastegate(link, params, lp, up, dn, ctx):
    """(M.2), exhaust gas, area ``Amax Cd x`` with x the lag state ``link.option("actuator")``
    (0 = closed, 1 = fully open): ``lp = {"Amax", "Cd", "delta"}``."""
    R, cp = _gas(params, "exhaust")
    k = cp / (cp - R)
    x = jnp.clip(ctx["lag"][link.option("actuator", "wastegate")], 0.0, 1.0)
    W = C.compressible_flow(up.p, up.T, dn.p, dn.T, lp["Amax"] * lp["Cd"] * x, R, k, lp["delta"])
    return _passive(W, up, dn, cp, {"W": W, "opening": x})


def link_compressor(link, params, lp, up, dn, ctx):
    """Compressor from ``up`` (inlet) to ``dn`` (outlet) on shaft ``link.option("shaft")``; option
    ``model``: ``"vep4"`` ((C.1)-(C.4) with ``lp`` a :class:`~jturbo.mvem.turbo.Vep4CompressorParams`
    field dict) or ``"fitted"`` (the model's ``turbo_models`` entry). Outlet temperature and power (1.10)-(1.12)."""
    R, cp = _gas(params, "air")
    k = cp / (cp - R)
    omega = ctx["omega"][link.option("shaft", "turbo")]
    if link.option("model", "vep4") == "fitted":
        W, eta = ctx["model"].turbo_model(link.name)(up.T, up.p, dn.p, omega)
    else:
        W, eta = TB.vep4_compressor(TB.Vep4CompressorParams(**lp), R, k, up.T, up.p, dn.p, omega)
    Pi = jnp.maximum(dn.p / up.p, 1e-3)
    T_out = TB.compressor_outlet(up.T, Pi, eta, k)
    power = W * cp * (T_out - up.T)
    H_dn = W * cp * jnp.where(W >= 0.0, T_out, dn.T)
    H_up = W * cp * jnp.where(W >= 0.0, up.T, dn.T)
    return LinkOut(W, H_up, W, H_dn, -power, {"W": W, "eta": eta, "T_out": T_out, "Pi": dn.p / up.p,
                                               "power": power})


def link_turbine(link, params, lp, up, dn, ctx):
    """Turbine from ``up`` (inlet) to ``dn``; option ``model`` ``"vep4"`` ((T.1) with efficiency option
    ``efficiency`` = ``"published"`` (T.2) or ``"bounded"`` (T.3)) or ``"fitted"``."""
    R, cp = _gas(params, "exhaust")
    k = cp / (cp - R)
    omega = ctx["omega"][link.option("shaft", "turbo")]
    if link.option("model", "vep4") == "fitted":
        W, eta = ctx["model"].turbo_model(link.name)(up.T, up.p, dn.p, omega)
    else:
        tp = TB.Vep4TurbineParams(**lp)
        W = TB.vep4_turbine_flow(tp, up.T, up.p, dn.p)
        if link.option("efficiency", "published") == "bounded":
            eta = TB.vep4_turbine_efficiency_bounded(tp, up.T, up.p, dn.p, omega, cp, k)
        else:
            eta = TB.vep4_turbine_efficiency_published(tp, W, up.T, up.p, dn.p, omega, cp, k)
    Pi_t = jnp.minimum(dn.p / up.p, 1.0 - 1e-9)
    dh = TB.turbine_specific_work_isentropic(up.T, Pi_t, cp, k)
    power = W * eta * dh
    T_out = up.T - eta * dh / cp
    H_up = W * cp * up.T
    H_dn = W * cp * T_out
    return LinkOut(W, H_up, W, H_dn, power, {"W": W, "eta": eta, "T_out": T_out, "power": power})


def link_engine(link, params, lp, up, dn, ctx):
    """Engine from the intake manifold ``up`` to the exhaust manifold ``dn``, (M.6)-(M.7) and exhaust
    temperature; inputs ``speed_rpm`` and ``lambda`` (W_f = W_ac / (lambda AFs)). Option ``eta_vol``:
    ``"published"`` (the polynomial in p_im [kPa], floored at 25 kPa as published) or ``"bounded"``
    (the polynomial clamped to its identified pressure range ``p_fit_lo_kPa..p_fit_hi_kPa`` and the
    result to [0.05, 1.0]). Published volumetric efficiency:
    ``eta_vol = C(p_im) (r_c - (p_em/p_im)^(1/k_exh)) / (r_c - 1) T_im / T_in`` with
    ``T_in = T_im - c_evap (1/lambda - 1)``."""
    Ra, cpa = _gas(params, "air")
    Re, cpe = _gas(params, "exhaust")
    ke = cpe / (cpe - Re)
    u = ctx["u"]
    omega_e = u["speed_rpm"] * jnp.pi / 30.0
    p_kpa = jnp.maximum(up.p, 2.5e4) * 1e-3
    if link.option("eta_vol", "published") == "bounded":
        p_kpa = jnp.clip(p_kpa, lp["p_fit_lo_kPa"], lp["p_fit_hi_kPa"])
    c_vol = C.polynomial(lp["eta_vol_poly"], p_kpa)
    T_in = up.T - lp["c_evap"] * (1.0 / u["lambda"] - 1.0)  # fuel evaporation cooling (published)
    eta_vol = c_vol * C.residual_gas_factor(dn.p, up.p, lp["r_c"], ke) * up.T / T_in
    if link.option("eta_vol", "published") == "bounded":
        eta_vol = jnp.clip(eta_vol, 0.05, 1.0)
    W_ac = C.engine_air_flow(eta_vol, lp["V_d"], omega_e, up.p, up.T, Ra, lp["n_r"])
    W_f = W_ac / (u["lambda"] * lp["AFs"])
    dtheta = _ignition_offset(lp, omega_e, up.p)
    eta_ign = C.ignition_efficiency(dtheta, lp["c_ign2"], lp["c_ign3"])
    tq_ig = C.indicated_torque(W_f, W_ac, lp["AFs"], lp["q_lhv"], lp["eta_ig"], eta_ign, omega_e)
    tq_p = C.pumping_torque(dn.p, up.p, lp["V_d"], lp["n_r"])
    S_p = C.mean_piston_speed(omega_e, lp["stroke"])
    bmep = lp["C_tq1"] + lp["C_tq2"] * up.p
    tq_f = C.friction_torque(C.fmep(S_p, bmep, lp["bore"], lp["Pi_bl"], lp["xi_aux"]), lp["V_d"], lp["n_r"])
    W_e = W_ac + W_f
    T_amb = params["boundaries"]["ambient"]["T"]
    T_e = C.engine_out_temperature(W_e, lp["T0"], lp["K_t"])
    T_ti = C.exhaust_pipe_cooling(T_e, T_amb, W_e, lp["h_tot"], lp["A_em"], cpe, lp["n_pipes"])
    torque = tq_ig - tq_f - tq_p
    extra = {"W_air": W_ac, "W_fuel": W_f, "eta_vol": eta_vol, "torque": torque, "torque_ig": tq_ig,
             "torque_fric": tq_f, "torque_pump": tq_p, "T_exh": T_ti, "dtheta": dtheta}
    return LinkOut(W_ac, W_ac * cpa * up.T, W_e, W_e * cpe * T_ti, jnp.zeros_like(W_ac), extra)


def _ignition_offset(lp, omega_e, p_im):
    """Ignition offset [deg] by bilinear interpolation in the grid (rows: speed [rev/s], columns: p_im
    [kPa]), clamped to the grid (the published code fills 0 outside)."""
    if "ign_grid" not in lp:
        return jnp.zeros_like(p_im)
    n = omega_e / (2.0 * jnp.pi)
    ng, pg, z = lp["ign_speed_rps"], lp["ign_p_kPa"], lp["ign_grid"]
    x = jnp.clip(n, ng[0], ng[-1])
    yk = jnp.clip(p_im * 1e-3, pg[0], pg[-1])
    i = jnp.clip(jnp.searchsorted(ng, x) - 1, 0, ng.shape[0] - 2)
    j = jnp.clip(jnp.searchsorted(pg, yk) - 1, 0, pg.shape[0] - 2)
    tx = (x - ng[i]) / (ng[i + 1] - ng[i])
    ty = (yk - pg[j]) / (pg[j + 1] - pg[j])
    return ((1 - tx) * (1 - ty) * z[i, j] + tx * (1 - ty) * z[i + 1, j] + (1 - tx) * ty * z[i, j + 1]
            + tx * ty * z[i + 1, j + 1])


LINK_KINDS: dict[str, Callable] = {
    "incompressible": link_incompressible,
    "compressible": link_compressible,
    "throttle": link_throttle,
    "intercooler": link_intercooler,
    "wastegate": link_wastegate,
    "compressor": link_compressor,
    "turbine": link_turbine,
    "engine": link_engine,
}


# ---- right-hand side ---------------------------------------------------------------------------------
def evaluate(model: Model, params: dict, y, u):
    """(dy/dt scaled, outputs dict) at state ``y`` and input vector ``u`` (see module docstring)."""
    p, T, omega, lag = model.unpack(y)
    uu = {name: u[i] for i, name in enumerate(model.inputs)}
    nodes = {v.name: Node(p[i], T[i]) for i, v in enumerate(model.volumes)}
    for b in model.boundaries:
        bp = params["boundaries"][b]
        nodes[b] = Node(jnp.asarray(bp["p"], float), jnp.asarray(bp["T"], float))
    ctx = {"u": uu, "omega": {s.name: omega[i] for i, s in enumerate(model.shafts)},
           "lag": {lg.name: lag[i] for i, lg in enumerate(model.lags)}, "model": model}
    nv = model.n_volumes
    W_net = [jnp.zeros(()) for _ in range(nv)]
    H_net = [jnp.zeros(()) for _ in range(nv)]
    power = {}
    outs = {}
    index = {v.name: i for i, v in enumerate(model.volumes)}
    for link in model.links:
        lp = params["links"].get(link.name, {})
        o = LINK_KINDS[link.kind](link, params, lp, nodes[link.up], nodes[link.down], ctx)
        if link.up in index:
            W_net[index[link.up]] = W_net[index[link.up]] - o.W_up
            H_net[index[link.up]] = H_net[index[link.up]] - o.H_up
        if link.down in index:
            W_net[index[link.down]] = W_net[index[link.down]] + o.W_dn
            H_net[index[link.down]] = H_net[index[link.down]] + o.H_dn
        power[link.name] = o.power
        outs[link.name] = o.extra
    dp, dT = [], []
    for i, v in enumerate(model.volumes):
        R, cp = _gas(params, v.gas)
        Vol = params["volumes"][v.name]
        a, b = C.volume_derivatives(p[i], T[i], Vol, R, cp - R, W_net[i], H_net[i], v.isothermal)
        dp.append(a)
        dT.append(b)
    domega = []
    for s in model.shafts:
        sp = params["shafts"][s.name]
        P_t, P_c = power[s.turbine], -power[s.compressor]
        domega.append(C.shaft_acceleration(omega[model.shaft_index(s.name)], P_t, P_c, sp["J"], sp["xi"]))
    dlag = [C.first_order_lag(lag[i], uu[lg.command], params["lags"][lg.name][lg.tau_param])
            for i, lg in enumerate(model.lags)]
    dy = jnp.concatenate([jnp.stack(dp) / P_SCALE if dp else jnp.zeros(0),
                          jnp.stack(dT) / T_SCALE if dT else jnp.zeros(0),
                          jnp.stack(domega) / OMEGA_SCALE if domega else jnp.zeros(0),
                          jnp.stack(dlag) if dlag else jnp.zeros(0)])
    outs["_states"] = {"p": p, "T": T, "omega": omega, "lag": lag}
    outs["_flows"] = {"W_net": jnp.stack(W_net), "H_net": jnp.stack(H_net)}
    return dy, outs


def rhs(model: Model, params, y, u):
    """Scaled dy/dt (the ODE right-hand side)."""
    return evaluate(model, params, y, u)[0]


def named_outputs(model: Model, params, y, u) -> dict:
    """The model's declared outputs (``model.outputs``) as a dict of scalars."""
    _, outs = evaluate(model, params, y, u)
    p, T, omega, lag = model.unpack(y)
    res = {}
    for name, (where, what, key) in model.outputs:
        if where == "volume":
            i = model.volume_index(what)
            res[name] = p[i] if key == "p" else T[i]
        elif where == "shaft":
            res[name] = omega[model.shaft_index(what)]
        elif where == "lag":
            res[name] = lag[model.lag_index(what)]
        else:
            res[name] = outs[what][key]
    return res


# ---- inputs and integration ------------------------------------------------------------------------------
class ConstantInputs(eqx.Module):
    u: jax.Array

    def evaluate(self, t):
        return self.u


class InterpolatedInputs(eqx.Module):
    """Inputs linearly interpolated in time (``ts`` (n,), ``us`` (n, n_inputs)); held beyond the ends."""

    ts: jax.Array
    us: jax.Array

    def evaluate(self, t):
        return jax.vmap(lambda col: jnp.interp(t, self.ts, col), in_axes=1)(self.us)


class SolverOptions(NamedTuple):
    """Integration settings (measurements: docs/notes/mvem_vep4.md, "Solver choice").

    ``solver``: ``"kvaerno5"`` (default; implicit ESDIRK, its stage equations solved by optimistix'
    full Newton method), ``"kvaerno3"`` (same, 3rd order), ``"tsit5"`` (explicit; compiles ~3x faster,
    but the throttle/manifold mode reaches ~1.6e4 1/s at wide-open throttle, so its step is stability-
    bound at ~0.2 ms there), ``"kvaerno5_chord"`` (diffrax' default chord iteration with a frozen Jacobian:
    its stage solves fail at large steps on this model, >50 % of the steps are rejected; kept for
    comparison). Step control: PI controller (``pcoeff``, ``icoeff``; 0, 1 is the plain I controller)
    on the scaled state with one ``rtol``/``atol``. ``adjoint``: ``"recursive"`` (diffrax'
    checkpointed reverse mode, default) or ``"forward"`` (``diffrax.ForwardMode``: ``jax.jvp``/``jacfwd``
    through the solve, what Levenberg-Marquardt Jacobians of few parameters want; identification).
    ``fixed_dt`` > 0: constant steps of that size instead of step control (the solution is then a smooth
    function of the parameters; forward-mode tangents through the PI controller's step-size choices were
    wrong by orders of magnitude on VEP4 transients, docs/notes/mvem.md)."""

    rtol: float = 1e-7
    atol: float = 1e-9
    dt0: float = 1e-4
    max_steps: int = 20_000
    solver: str = "kvaerno5"
    pcoeff: float = 0.3
    icoeff: float = 0.4
    adjoint: str = "recursive"
    fixed_dt: float = 0.0


def _newton_root_finder():
    return diffrax.with_stepsize_controller_tols(optx.Newton)()


_SOLVERS = {"kvaerno5": lambda: diffrax.Kvaerno5(root_finder=_newton_root_finder()),
            "kvaerno3": lambda: diffrax.Kvaerno3(root_finder=_newton_root_finder()),
            "kvaerno5_chord": diffrax.Kvaerno5, "tsit5": diffrax.Tsit5}


def solver_for(options: SolverOptions):
    """The diffrax solver named by ``options.solver`` (:class:`ModelError` for an unknown name)."""
    if options.solver not in _SOLVERS:
        raise ModelError(f"unknown ODE solver '{options.solver}' (expected one of {', '.join(sorted(_SOLVERS))})")
    return _SOLVERS[options.solver]()


def simulate(model: Model, params, y0, inputs, t_out, options: SolverOptions = SolverOptions()):
    """Integrate from ``y0`` at ``t_out[0]``; return (scaled states (len(t_out), n), diffrax solution).

    ``inputs`` an object with ``evaluate(t) -> u`` (:class:`ConstantInputs`, :class:`InterpolatedInputs`).
    Failed integrations return NaN states (``sol.result`` says why); never a silent partial result.
    """
    t_out = jnp.asarray(t_out, float)
    term = diffrax.ODETerm(lambda t, y, args: rhs(model, args[0], y, args[1].evaluate(t)))
    if options.fixed_dt > 0:
        controller, dt0 = diffrax.ConstantStepSize(), options.fixed_dt
    else:
        controller = diffrax.PIDController(rtol=options.rtol, atol=options.atol, pcoeff=options.pcoeff,
                                           icoeff=options.icoeff)
        dt0 = options.dt0
    sol = diffrax.diffeqsolve(
        term, solver_for(options), t0=t_out[0], t1=t_out[-1], dt0=dt0, y0=jnp.asarray(y0, float),
        args=(params, inputs), saveat=diffrax.SaveAt(ts=t_out), stepsize_controller=controller,
        max_steps=options.max_steps, throw=False,
        adjoint=diffrax.ForwardMode() if options.adjoint == "forward" else diffrax.RecursiveCheckpointAdjoint())
    bad = sol.result != diffrax.RESULTS.successful
    return jnp.where(bad, jnp.nan, sol.ys), sol


@functools.lru_cache(maxsize=128)
def compiled_simulate(model: Model, options: SolverOptions = SolverOptions()):
    """jit-compiled ``(params, y0, inputs, t_out) -> states`` for one model (shared by callers/tests)."""
    return jax.jit(lambda params, y0, inputs, t_out: simulate(model, params, y0, inputs, t_out, options)[0])


@functools.lru_cache(maxsize=128)
def compiled_batch_simulate(model: Model, options: SolverOptions = SolverOptions()):
    """jit(vmap) over scenarios: ``(params, y0 (B, n), inputs (batched pytree), t_out) -> (B, T, n)``."""
    one = lambda params, y0, inputs, t_out: simulate(model, params, y0, inputs, t_out, options)[0]  # noqa: E731
    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, None)))

"""A small MLP turbine map with physics penalties (Moraal "Variable geometry turbine", spec 03 §3.4, §3.6).

One hidden layer of ``hidden`` tanh neurons maps normalised inputs to the two outputs:

    u = [N / N_ref, (beta - 1) / (beta_ref - 1), t(xi)]       (t: vane position normalised to [-1, 1];
                                                                 dropped for a fixed-geometry map)
    [y_m, y_eta] = W2^T tanh(W1^T u + b1) + b2
    m = m_ref * y_m   [map flow unit],     eta = soft_unit(y_eta)   (a smooth map onto (0, 1))

Moraal's 3-neuron network fitted the mapped points but extrapolated to 10 krpm without physical sense
unless artificial points were added. Here the artificial points are *virtual points* with penalties
(spec 03 §3.6), each a residual of weight ``penalty_weight`` (normalised units: a penalty residual of
0.01 costs as much as a 1 % flow error at one mapped point):

- zero flow: y_m = 0 at beta = 1 for speeds 10–70 % of the lowest mapped speed (beta_0 ~ 1 at low speed),
  and relu(y_m) at beta = 1 at the mapped speeds (there beta_0 >= 1, so the flow at beta = 1 is <= 0);
- monotone in expansion ratio: relu(-dy_m/du_2) on a grid of speed (10 % and 50 % of the lowest mapped
  speed, then 3 speeds from the lowest to the top), expansion ratio (6 values from 1 to 1.25 beta_ref) and
  vane position (measured and midway);
- monotone in vane opening (VGT maps): relu(-dy_m/dt) on the same grid (jturbo's convention 1 = open);
- efficiency in (0, 1): relu(-y_eta) + relu(y_eta - 1) on the same grid, so the guard ``soft_unit`` stays
  in its identity range where the model extrapolates (the guard alone would hide a wild network).

The data residuals are the relative flow errors and the efficiency errors (fractions; the
low-expansion-ratio option of the base class applies). The fit is :func:`jturbo.fitting.multistart`:
``n_starts`` deterministic starts (start 0: the seeded Glorot-uniform initialisation; the others uniform
in the same ranges) solved by Levenberg–Marquardt as one vmapped batch; the best converged start wins.
A network has no meaningful parameter covariance (symmetries), so none is computed.

Parameters ``{"flow": {"W1": (d, H), "b1": (H,), "W2": (H, 2), "b2": (2,)}, "eff": {}}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.guards import soft_unit
from jturbo.maps import TurbineMap
from jturbo.turbine import scales as sc
from jturbo.turbine import vane as vb
from jturbo.turbine.base import (AbstractTurbineFamily, FamilyError, TurbineFit, check_direction, finish,
                                 padded_points, _pad)

LOW_SPEED_FRACTIONS = (0.1, 0.4, 0.7)
GRID_LOW_SPEED_FRACTIONS = (0.1, 0.5)
N_GRID_SPEEDS = 3
N_GRID_RATIOS = 6
RATIO_EXTENT = 1.25


def n_inputs(scales: sc.TurbineScales) -> int:
    return 3 if scales.n_vanes > 1 else 2


def inputs(scales: sc.TurbineScales, speed, expansion_ratio, vane, d: int):
    """Normalised network inputs u (d,) at one point."""
    u = [speed / scales.speed_ref, (expansion_ratio - 1.0) / (scales.ratio_ref - 1.0)]
    if d == 3:
        u.append(vb.normalised_position(scales.vanes, vane))
    return jnp.stack(u)


def network(net: dict, u):
    """Raw outputs [y_m, y_eta] of the one-hidden-layer tanh network."""
    return jnp.tanh(u @ net["W1"] + net["b1"]) @ net["W2"] + net["b2"]


def _relu(x):
    return jnp.maximum(x, 0.0)


def mlp_residual(net, data):
    """Data residuals (relative flow, efficiency) and the physics penalties on the virtual points."""
    out = jax.vmap(network, in_axes=(None, 0))(net, data["U"])
    r_flow = (out[:, 0] * data["flow_ref"] / data["flow"] - 1.0) * data["w_flow"]
    r_eff = (soft_unit(out[:, 1]) - data["eta"]) * data["w_eff"]
    lam = data["penalty"]
    r_zero = lam * jax.vmap(network, in_axes=(None, 0))(net, data["U_zero"])[:, 0]
    r_zero_neg = lam * _relu(jax.vmap(network, in_axes=(None, 0))(net, data["U_zero_hi"])[:, 0])
    grid = data["U_grid"]
    jac = jax.vmap(jax.jacfwd(network, argnums=1), in_axes=(None, 0))(net, grid)  # (n, 2, d)
    r_mono = lam * _relu(-jac[:, 0, 1])
    raw_eta = jax.vmap(network, in_axes=(None, 0))(net, grid)[:, 1]
    r_unit = lam * (_relu(-raw_eta) + _relu(raw_eta - 1.0))
    parts = [r_flow, r_eff, r_zero, r_zero_neg, r_mono, r_unit]
    if grid.shape[1] == 3:
        parts.append(lam * data["w_vane"] * _relu(-jac[:, 0, 2]))
    return jnp.concatenate(parts)


def virtual_points(m: TurbineMap, scales: sc.TurbineScales, d: int) -> dict:
    """Normalised input arrays of the virtual points (see module docstring)."""
    line_speeds = np.asarray(m.line_speeds, float) / scales.speed_ref
    s_min = float(line_speeds.min())
    low = [f * s_min for f in LOW_SPEED_FRACTIONS]
    mapped = list(np.linspace(s_min, 1.0, N_GRID_SPEEDS))
    grid_speeds = [f * s_min for f in GRID_LOW_SPEED_FRACTIONS] + mapped
    u2_max = (RATIO_EXTENT * scales.ratio_ref - 1.0) / (scales.ratio_ref - 1.0)
    u2 = np.linspace(0.0, u2_max, N_GRID_RATIOS)
    if d == 3:
        t = np.asarray(vb.normalised_position(scales.vanes, np.asarray(scales.vanes)))
        tv = np.unique(np.concatenate([t, 0.5 * (t[1:] + t[:-1])]))
    else:
        tv = np.zeros(1)

    def mesh(speeds, ratios):
        s, r, v = np.meshgrid(np.asarray(speeds), np.asarray(ratios), tv, indexing="ij")
        cols = [s.ravel(), r.ravel()] + ([v.ravel()] if d == 3 else [])
        return np.column_stack(cols)

    return {"U_zero": mesh(low, [0.0]), "U_zero_hi": mesh(mapped, [0.0]), "U_grid": mesh(grid_speeds, u2)}


def glorot(rng, d: int, hidden: int) -> dict:
    """Glorot-uniform weights, zero biases (numpy)."""
    l1, l2 = np.sqrt(6.0 / (d + hidden)), np.sqrt(6.0 / (hidden + 2))
    return {"W1": rng.uniform(-l1, l1, (d, hidden)), "b1": np.zeros(hidden),
            "W2": rng.uniform(-l2, l2, (hidden, 2)), "b2": np.zeros(2)}


@dataclass(frozen=True)
class TurbineMLP(AbstractTurbineFamily):
    """One-hidden-layer MLP (speed, expansion ratio, vane) -> (flow, efficiency) with physics penalties.

    Options: ``hidden`` neurons, ``n_starts`` (multistart, one vmapped batch), ``seed``,
    ``penalty_weight`` (0 switches the physics penalties off: Moraal's plain network), ``rtol`` (relative
    cost decrease that ends a start; networks rarely reach the engine's default 1e-10 within ``max_steps``).
    The base options ``low_ratio_cutoff`` / ``low_ratio_weight`` apply (to the efficiency residuals);
    ``vane_model``, ``vane_degree`` and ``min_curvature`` belong to the U/C efficiency model and do not.
    """

    name = "mlp_turbine"
    description = ("MLP (speed, expansion ratio, vane) -> (flow, efficiency), one tanh hidden layer, multistart, "
                   "physics penalties on virtual points (zero flow at beta_0, monotone in beta and vane, eta in (0,1))")

    hidden: int = 10
    n_starts: int = 6
    seed: int = 0
    penalty_weight: float = 1.0
    max_steps: int = 500
    rtol: float = 1e-5

    def __post_init__(self):
        super().__post_init__()
        if int(self.hidden) < 1 or int(self.n_starts) < 1:
            raise FamilyError(f"mlp_turbine: hidden and n_starts must be >= 1, got {self.hidden}, {self.n_starts}")
        if not float(self.penalty_weight) >= 0.0:
            raise FamilyError(f"mlp_turbine: penalty_weight must be >= 0, got {self.penalty_weight!r}")

    # ---- pure model ---------------------------------------------------------------------------------
    def _out(self, params, scales, speed, expansion_ratio, vane):
        net = params["flow"]
        return network(net, inputs(scales, speed, expansion_ratio, vane, net["W1"].shape[0]))

    def mass_flow(self, params, scales, speed, expansion_ratio, vane):
        return scales.flow_ref * self._out(params, scales, speed, expansion_ratio, vane)[0]

    def efficiency(self, params, scales, speed, expansion_ratio, vane):
        return soft_unit(self._out(params, scales, speed, expansion_ratio, vane)[1])

    def zero_flow_ratio(self, params, scales, speed, vane):
        """Bisection (60 halvings) for the flow's zero in beta in [0.5, beta_ref]; 0.5 where the flow is still
        positive there, +inf where it is not positive at beta_ref (no zero in the bracket)."""

        def flow(b):
            return self.mass_flow(params, scales, speed, b, vane)

        lo, hi = jnp.asarray(0.5), jnp.asarray(scales.ratio_ref, float)

        def step(_, ab):
            a, b = ab
            mid = 0.5 * (a + b)
            pos = flow(mid) > 0
            return jnp.where(pos, a, mid), jnp.where(pos, mid, b)

        a, b = jax.lax.fori_loop(0, 60, step, (lo, hi))
        root = 0.5 * (a + b)
        return jnp.where(flow(lo) > 0, lo, jnp.where(flow(hi) > 0, root, jnp.inf))

    # ---- set-up and fit -------------------------------------------------------------------------------
    def init_params(self, m: TurbineMap, scales: sc.TurbineScales) -> dict:
        d = n_inputs(scales)
        net = glorot(np.random.default_rng(self.seed), d, int(self.hidden))
        net["b2"] = np.array([float(np.mean(m.mass_flow)) / scales.flow_ref,
                              float(np.mean(m.efficiency[m.efficiency > 0])) if m.efficiency is not None else 0.5])
        return {"flow": net, "eff": {}}

    def start_bounds(self, p0: dict) -> tuple[dict, dict]:
        """Uniform start ranges: the Glorot ranges for the weights, +-1 for b1, +-0.3 around b2."""
        net = p0["flow"]
        d, h = net["W1"].shape
        l1, l2 = np.sqrt(6.0 / (d + h)), np.sqrt(6.0 / (h + 2))
        lo = {"W1": -l1, "b1": -1.0, "W2": -l2, "b2": np.asarray(net["b2"]) - 0.3}
        hi = {"W1": l1, "b1": 1.0, "W2": l2, "b2": np.asarray(net["b2"]) + 0.3}
        return lo, hi

    def fit_procedure(self, m: TurbineMap, direction: str = "I", *, max_steps: int | None = None, **lsq) -> TurbineFit:
        from jturbo.fitting import SolverOptions, multistart

        check_direction(self, direction)
        self.check_map(m)
        max_steps = self.max_steps if max_steps is None else int(max_steps)
        scales, nominal = sc.scales_for(m)
        d = n_inputs(scales)
        pts = padded_points(m)
        U = np.asarray(jax.vmap(lambda s, b, v: inputs(scales, s, b, v, d))(
            jnp.asarray(pts["speed"]), jnp.asarray(pts["ratio"]), jnp.asarray(pts["vane"])))
        w_eff = pts["weight"] * _pad(self.eff_weights(m), pts["weight"].size)
        notes = []
        if m.efficiency is None or not np.any(w_eff > 0):
            notes.append(f"{self.name}: no efficiency data; the efficiency output is unconstrained by data")
        data = {"U": U, "flow": pts["flow"], "eta": pts["eta"], "w_flow": pts["weight"], "w_eff": w_eff,
                "flow_ref": np.asarray(scales.flow_ref), "penalty": np.asarray(float(self.penalty_weight)),
                "w_vane": np.asarray(1.0), **virtual_points(m, scales, d)}
        p0 = self.init_params(m, scales)
        best, summary = multistart(mlp_residual, p0["flow"], data, n_starts=int(self.n_starts), seed=int(self.seed),
                                   bounds=self.start_bounds(p0),
                                   options=SolverOptions.from_keywords(max_steps=max_steps, covariance=False,
                                                                       rtol=float(lsq.pop("rtol", self.rtol)), **lsq))
        notes.append(f"{self.name}: {summary}")
        params = {"flow": best.params, "eff": {}}
        nan = jax.tree_util.tree_map(lambda a: np.full(np.shape(a), np.nan), params)  # no covariance for a network
        fit = finish(self, m, scales, nominal, params, {"joint": best}, notes, param_std=nan,
                     efficiency_fitted=bool(np.any(w_eff > 0)), extra={"multistart": summary.to_dict()})
        return fit

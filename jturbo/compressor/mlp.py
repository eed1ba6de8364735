"""Neural-network compressor maps (registry ``mlp``, ``mlp_model1``; Moraal M38–M39, spec 02 §2.6).

One hidden layer of ``hidden`` neurons with activation f (``tanh``, or the logistic ``sigmoid``), spec (M39)::

    y = W2^T f(W1^T u + b1) + b2                      (nu + ny + 1) nn + ny coefficients

**Model II** (:class:`CompressorMLP`, ``mlp``): inputs ``u = [2 N / N_ref - 1, 2 m / m_end(N) - 1]``
(speed normalised by the top mapped speed N_ref; flow by the affine line end ``m_end(N) = c0 + c1 N`` of
:func:`jturbo.compressor.physics.line_end_coefficients`, so every speed line spans the same input range),
two outputs from ONE network. The pressure-ratio output is normalised by the centrifugal head scaling
(the isentropic head grows like the tip speed squared)::

    h   = h_ref (N / N_ref)^2 y_0,  h_ref = Pi_ref^((gamma-1)/gamma) - 1     (Pi_ref: largest mapped Pi)
    Pi  = P(1 + h)^(gamma / (gamma - 1))            (gamma = 1.4; P(b) = b above HEAD_FLOOR = 1e-3 and
                                                      1e-3 exp((b - 1e-3)/1e-3) below: positive and C¹)
    eta = e + (1 - 2 e) soft_unit(y_1)             (soft_unit: a smooth map onto (0, 1), jturbo.compressor.guards;
                                                      e = EFF_FLOOR = 1e-9 keeps eta strictly inside (0, 1)
                                                      where soft_unit underflows to 0 far outside the map)

so Pi -> 1 at standstill for every network (§2.8 item 1 holds by construction) and the first output is a
head coefficient (spec 01 §1.4). These normalisations are fixed, data-derived maps, not coefficients. On
GT35V (256 starts) they lowered the best in-map cost from 2.7e-3 (``Pi = 1 + (Pi_ref - 1) y_0``, flow by
its largest mapped value, efficiency weight 1/3) to 9.9e-4 (efficiency weight 0.27). 3 neurons: 17
coefficients, 4 (the default): 22 — Moraal's two networks. The efficiency residual is weighted by
``efficiency_weight`` (one efficiency point weighs like ``efficiency_weight`` % of pressure-ratio error).
The joint network trades the two errors off, so the weight decides where on that trade-off the fit lands.
Default ``efficiency_weight=None``: **tolerance-balanced** (:meth:`CompressorMLP._balance_weight`): the
multistart runs at the ratio of the target tolerances, ``w0 = PR_TOLERANCE / EFF_TOLERANCE`` (0.5 % : 1.5
points = 1/3, the in-map accuracy asked of a map model), then the ``BALANCE_STARTS`` (4) best distinct starts are
refitted in one batch at every weight of ``w0 x BALANCE_FACTORS`` (0.25 ... 2) and the lane with the
smallest ``max(PR RMS / PR_TOLERANCE, efficiency RMS / EFF_TOLERANCE)`` wins (the weight is chosen per map
by a stated criterion, not tuned to one map). Measured on GT35V: it picks w = 0.236, 0.467 % / 1.54
points (the efficiency tolerance is missed by 0.04 points); the multistart at the fixed w0 alone gives
0.59 % / 0.88 points; a full multistart at the fixed weight 0.27 (found by a sweep on GT35V, so not a
default) reaches 0.48 % / 1.46 points: the refits from w0's best starts do not reach that basin. A number
fixes the weight (no balancing).

**Model I** (:class:`CompressorMLPModel1`, ``mlp_model1``): flow from (speed, pressure ratio), one output,
``u = [2 N / N_ref - 1, 2 (Pi - 1) / (Pi_ref - 1) - 1]``, ``m = m_ref y_0`` (13 coefficients with 3
neurons, 17 with 4). It predicts no efficiency: an efficiency over (speed, flow) would need the network's
inverse.

Parameters ``{"flow": {"W1", "b1", "W2", "b2", "ref", "line_end"}, "eff": {}}``: ``ref = (N_ref, m_ref,
Pi_ref)`` and ``line_end = (c0, c1)`` are data-derived constants held fixed in the fit (not counted as
coefficients). A black box has no choke: ``flow_limits`` returns ``(0, c0 + c1 N)``, the affine line end of
:func:`jturbo.compressor.physics.line_end_coefficients` (the map's choke flow extended to Pi ~ 1, affine in
speed and nonzero at standstill), so sanity grids and speed lines stop where the model is meant to be used.

Fit: the residual is the relative error of the predicted variable (Pi for Model II, flow for Model I) at
every mapped point, plus (Model II) ``efficiency_weight`` x the efficiency error in fractions. Multistart
(:func:`jturbo.fitting.multistart`): ``n_starts`` (default 256) deterministic starts — start 0 the seeded
Glorot-uniform initialisation, the others uniform in the Glorot ranges (biases b1 in +-1, b2 +-0.3 around
the data mean) — solved by Levenberg–Marquardt as ONE vmapped batch (``method="adam"``: Adam (optax)
through the engine). The lowest final cost wins (converged or stopped by ``max_steps``; the notes say which).

Physics (``physics_weight > 0``): the ``POLISH_STARTS`` (8) lowest-cost distinct starts of the plain
multistart are refitted in one batch with ``physics_weight`` x the virtual-point penalties added, on a grid
of ``MLP_GRID_SPEEDS`` x ``MLP_GRID_FLOWS`` points (denser than the default: between grid speeds a network
can still cross or rise); the lowest penalised cost wins. Model II uses penalties 1–6 of
:func:`jturbo.compressor.physics.penalty_residuals` (the efficiency penalty is left out, see
:func:`_penalties_ii`); Model I states the requirements through the Model I network (:func:`model1_penalties`).
Penalising all 256 starts instead (``penalised_multistart=True``) costs ~40x the time; the statistics
are then those of the penalised starts.

Statistics (:func:`multistart_statistics`): every start's final cost and in-map RMS; a start *succeeds*
when its final cost is within ``SUCCESS_RTOL`` (10 %) of the best start's (it reached the best basin: Moraal's
"acceptable" starts), and is *acceptable* when its in-map errors meet the acceptance tolerances (Model II:
pressure-ratio RMS <= ``SUCCESS_PR_RMS`` = 0.5 % and efficiency RMS <= ``SUCCESS_EFF_RMS`` = 1.5 points;
Model I: flow RMS <= ``SUCCESS_FLOW_RMS`` = 2 %).
A network has no meaningful parameter covariance (hidden-unit symmetries): standard errors are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import physics
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError
from jturbo.compressor.guards import soft_unit
from jturbo.compressor.scales import Scales, scales_for
from jturbo.maps import CompressorMap

ACTIVATIONS = ("tanh", "sigmoid")
METHODS = ("lm", "adam")
#: physics fits: the plain multistart's best distinct starts refitted with the penalties, and their steps
POLISH_STARTS = 4
POLISH_STEPS = 200
#: steps the winning start may continue (alone) when the batch's ``max_steps`` stopped it
FINAL_STEPS = 3000
#: the MLP's virtual grid (denser than the default: only the few polished starts evaluate it)
MLP_GRID_SPEEDS = 80
MLP_GRID_FLOWS = 24
#: point-count buckets of the padded data (masked by zero weights)
MLP_BUCKETS = (64, 128, 256, 512, 1024, 4096, 16384, 65536)
#: success criterion of one start (module docstring)
SUCCESS_PR_RMS = 0.005
SUCCESS_EFF_RMS = 0.015
SUCCESS_FLOW_RMS = 0.02
SUCCESS_RTOL = 0.1
#: Model I penalty grid: pressure ratios per line
N_RATIO = 24
#: weight of the efficiency residual (fraction) against the relative pressure-ratio error
#: target tolerances of the two outputs (the in-map accuracy asked of a map model): their ratio is the
#: starting efficiency weight, their normalised errors are balanced by the default weight selection
PR_TOLERANCE = SUCCESS_PR_RMS
EFF_TOLERANCE = SUCCESS_EFF_RMS
#: weight balancing (module docstring): starts refitted, and the weights tried as multiples of w0
BALANCE_STARTS = 4
BALANCE_FACTORS = tuple(float(f) for f in np.geomspace(0.25, 2.0, 13))  # steps of 2^(1/4)
#: efficiency floor of the output map (module docstring)
EFF_FLOOR = 1e-9
#: heat-capacity ratio of the head normalisation (air) and the floor of 1 + head (module docstring)
GAMMA = 1.4
HEAD_FLOOR = 1e-3


def _act(name):
    return jnp.tanh if name == "tanh" else jax.nn.sigmoid


def network(net: dict, u, activation: str = "tanh"):
    """Raw outputs y (ny,) of the one-hidden-layer network, spec (M39)."""
    return _act(activation)(u @ net["W1"] + net["b1"]) @ net["W2"] + net["b2"]


def n_coefficients(hidden: int, n_out: int, n_in: int = 2) -> int:
    """(nu + ny + 1) nn + ny, spec (M39)."""
    return (n_in + n_out + 1) * int(hidden) + n_out


def _u2(ref, speed, x, x_ref):
    return jnp.stack([2.0 * speed / ref[0] - 1.0, 2.0 * x / x_ref - 1.0])


# ---- Model II kernels -----------------------------------------------------------------------------
def _positive(b, t=HEAD_FLOOR):
    """``b`` for b > t, else ``t exp((b - t) / t)``: positive, C¹ (value t and slope 1 at the joint)."""
    return jnp.where(b > t, b, t * jnp.exp((jnp.minimum(b, t) - t) / t))


def line_end(flow: dict, speed):
    """The affine line end ``c0 + c1 N`` stored with the parameters [map flow unit]."""
    c = flow["line_end"]
    return c[0] + c[1] * speed


def pr_and_eff(flow: dict, speed, mass_flow, activation: str):
    """(pressure ratio, raw efficiency output y_1) of the Model II network at one point (module docstring)."""
    ref = flow["ref"]
    y = network(flow, _u2(ref, speed, mass_flow, line_end(flow, speed)), activation)
    e = (GAMMA - 1.0) / GAMMA
    head = (ref[2] ** e - 1.0) * (speed / ref[0]) ** 2 * y[0]
    return _positive(1.0 + head) ** (1.0 / e), y[1]


def eta_of(y):
    """Efficiency from the raw output: ``EFF_FLOOR + (1 - 2 EFF_FLOOR) soft_unit(y)``, in (0, 1) for every y."""
    return EFF_FLOOR + (1.0 - 2.0 * EFF_FLOOR) * soft_unit(y)


def _data_residual_ii(flow, data, activation):
    pr, y_eta = jax.vmap(lambda s, q: pr_and_eff(flow, s, q, activation))(data["speed"], data["mass_flow"])
    r_pr = (pr / data["pressure_ratio"] - 1.0) * data["w"]
    r_eff = (eta_of(y_eta) - data["efficiency"]) * data["w_eff"]
    return jnp.concatenate([r_pr, r_eff])


def _penalties_ii(flow, grid, activation):
    """Penalties 1–6 of :mod:`jturbo.compressor.physics` on the pressure ratio, plus a surge-branch start:
    ``relu(Pi(N, 0) - Pi(N, m_1)) / max(Pi, 1)`` with m_1 the first grid flow of each line, i.e. each line
    leaves zero flow flat or rising (spec 02 §2.7: zero derivative at the zero-flow build-up point), so
    with the unimodal rule it rises to its top and then falls. Without it a network line whose zero-flow
    pressure ratio is its maximum can dip and rise again between two grid speeds, where no penalty sees it.

    The efficiency penalty (7) is left out: :func:`eta_of` keeps eta inside (0, 1) everywhere by
    construction (§2.8 item 5), and the penalty's pull on extrapolated efficiencies near the guard's floor
    costs in-map efficiency error through the hidden neurons both outputs share."""

    def pr(s, q):
        return pr_and_eff(flow, s, q, activation)[0]

    speeds, q = physics.grid_flows(grid)
    p0 = jax.vmap(pr)(speeds, q[:, 0])
    p1 = jax.vmap(pr)(speeds, q[:, 1])
    start = jax.nn.relu(p0 - p1) / jax.lax.stop_gradient(jnp.maximum(p0, 1.0))
    return jnp.concatenate([physics.penalty_residuals(pr, None, grid), start])


def residual_ii_tanh(flow, data):
    """Model II data residual (relative Pi error, efficiency error), tanh network."""
    return _data_residual_ii(flow, data, "tanh")


def residual_ii_sigmoid(flow, data):
    return _data_residual_ii(flow, data, "sigmoid")


def residual_ii_physics_tanh(flow, data):
    """Model II data residual and ``data["weight"]`` x the physics penalties, tanh network."""
    return jnp.concatenate([_data_residual_ii(flow, data, "tanh"),
                            data["weight"] * _penalties_ii(flow, data["grid"], "tanh")])


def residual_ii_physics_sigmoid(flow, data):
    return jnp.concatenate([_data_residual_ii(flow, data, "sigmoid"),
                            data["weight"] * _penalties_ii(flow, data["grid"], "sigmoid")])


# ---- Model I kernels ------------------------------------------------------------------------------
def flow_of(flow: dict, speed, pressure_ratio, activation: str):
    """Corrected flow of the Model I network at one point (map flow unit)."""
    ref = flow["ref"]
    u = jnp.stack([2.0 * speed / ref[0] - 1.0, 2.0 * (pressure_ratio - 1.0) / (ref[2] - 1.0) - 1.0])
    return ref[1] * network(flow, u, activation)[0]


def model1_grid(m: CompressorMap, *, n_speeds: int = physics.N_SPEEDS, n_ratio: int = N_RATIO) -> dict:
    """Virtual points of the Model I penalties: the speeds of :func:`physics.virtual_grid` and, on each,
    ``n_ratio`` pressure ratios from 1 to the line's top ``Pi_top(N)``: the mapped zero-slope points
    interpolated linearly in speed inside the map, and below the lowest mapped line the centrifugal head
    scaling ``Pi_top = 1 + (Pi_top,low - 1) (N / N_low)^2`` (spec 02 §2.8 item 1). Above its top a
    speed line has no point (surge), so a Model I map is only asked to behave below it."""
    from jturbo.compressor.lines import zero_slope_points

    base = physics.virtual_grid(m, None, n_speeds=n_speeds)
    zs = zero_slope_points(m)
    s, p = np.asarray(zs.speed, float), np.asarray(zs.pressure_ratio, float)
    order = np.argsort(s)
    s, p = s[order], p[order]
    speeds = np.asarray(base["speeds"])
    top = np.where(speeds < s[0], 1.0 + (p[0] - 1.0) * (speeds / s[0]) ** 2, np.interp(speeds, s, p))
    return dict(base, pr_top=jnp.asarray(top), rfrac=jnp.linspace(0.0, 1.0, int(n_ratio)))


def model1_penalties(flow_fn, grid: dict):
    """The §2.8 requirements through a Model I map ``flow_fn(speed, pressure_ratio)`` (1-D, unweighted;
    residuals relative to the largest mapped flow ``flow_max``): on each grid line (pressure ratios 1 ..
    Pi_top(N)): (1) ``m(N_eps, 1)`` = 0 (zero speed, zero flow at Pi = 1); (2) ``relu(m_{i+1} - m_i)``: flow
    non-increasing in pressure ratio (the stable branch, which is all a Model I map represents); (4)
    ``relu(m_j(Pi) - m_{j+1}(Pi))`` at the pressure ratios of line j: a higher speed passes more flow at
    the same pressure ratio (no crossing); (6) ``relu(-m)`` and ``relu(m - 1.5 m_max)`` (bounded, forward
    flow for Pi in [1, Pi_top]) and the curvature term of :mod:`physics` (smoothness)."""
    speeds = grid["speeds"]
    r = 1.0 + (grid["pr_top"][:, None] - 1.0) * grid["rfrac"][None, :]
    S, F = r.shape
    s_line = jnp.broadcast_to(speeds[:, None], (S, F))
    s_next = jnp.broadcast_to(speeds[1:, None], (S - 1, F))
    s_all = jnp.concatenate([s_line.ravel(), s_next.ravel(), grid["speed_eps"][None]])
    r_all = jnp.concatenate([r.ravel(), r[:-1].ravel(), jnp.ones(1)])
    q_all = jax.vmap(flow_fn)(s_all, r_all) / grid["flow_max"]
    q = q_all[: S * F].reshape(S, F)
    q_next = q_all[S * F: S * F + (S - 1) * F].reshape(S - 1, F)
    h = 1.0 / (F - 1)
    curv = (q[:, 2:] - 2.0 * q[:, 1:-1] + q[:, :-2]) / h**2
    return jnp.concatenate([q_all[-1:], jax.nn.relu(jnp.diff(q, axis=1)).ravel(),
                            jax.nn.relu(q[:-1] - q_next).ravel(), jax.nn.relu(-q).ravel(),
                            jax.nn.relu(q - physics.BOUND_FACTOR).ravel(),
                            (physics.SMOOTHNESS * curv * jnp.sqrt(h / S)).ravel()])


def _data_residual_i(flow, data, activation):
    q = jax.vmap(lambda s, p: flow_of(flow, s, p, activation))(data["speed"], data["pressure_ratio"])
    return (q / data["mass_flow"] - 1.0) * data["w"]


def residual_i_tanh(flow, data):
    """Model I data residual (relative flow error), tanh network."""
    return _data_residual_i(flow, data, "tanh")


def residual_i_sigmoid(flow, data):
    return _data_residual_i(flow, data, "sigmoid")


def residual_i_physics_tanh(flow, data):
    return jnp.concatenate([_data_residual_i(flow, data, "tanh"), data["weight"] * model1_penalties(
        lambda s, p: flow_of(flow, s, p, "tanh"), data["grid"])])


def residual_i_physics_sigmoid(flow, data):
    return jnp.concatenate([_data_residual_i(flow, data, "sigmoid"), data["weight"] * model1_penalties(
        lambda s, p: flow_of(flow, s, p, "sigmoid"), data["grid"])])


_RESIDUALS = {
    ("II", False, "tanh"): residual_ii_tanh, ("II", False, "sigmoid"): residual_ii_sigmoid,
    ("II", True, "tanh"): residual_ii_physics_tanh, ("II", True, "sigmoid"): residual_ii_physics_sigmoid,
    ("I", False, "tanh"): residual_i_tanh, ("I", False, "sigmoid"): residual_i_sigmoid,
    ("I", True, "tanh"): residual_i_physics_tanh, ("I", True, "sigmoid"): residual_i_physics_sigmoid,
}


# ---- set-up helpers -------------------------------------------------------------------------------
def glorot(rng, d: int, hidden: int, n_out: int) -> dict:
    """Glorot-uniform weights, zero biases (numpy)."""
    l1, l2 = np.sqrt(6.0 / (d + hidden)), np.sqrt(6.0 / (hidden + n_out))
    return {"W1": rng.uniform(-l1, l1, (d, hidden)), "b1": np.zeros(hidden),
            "W2": rng.uniform(-l2, l2, (hidden, n_out)), "b2": np.zeros(n_out)}


def _padded(m: CompressorMap, efficiency_weight: float = 1.0) -> dict:
    from jturbo.fitting import bucket_size

    n = m.n_points
    size = bucket_size(n, MLP_BUCKETS)
    mask = np.concatenate([np.ones(n), np.zeros(size - n)])

    def pad(a):
        a = np.asarray(a, float)
        return np.concatenate([a, np.repeat(a[-1:], size - n)])

    eff = np.asarray(m.efficiency, float) if m.efficiency is not None else np.zeros(n)
    w_eff = (eff > 0).astype(float) if m.efficiency is not None else np.zeros(n)
    return {"speed": pad(m.speed), "mass_flow": pad(m.mass_flow), "pressure_ratio": pad(m.pressure_ratio),
            "efficiency": pad(eff), "w": mask, "w_eff": float(efficiency_weight) * pad(w_eff) * mask}


@dataclass
class MLPFit(CompressorFit):
    """A :class:`CompressorFit` that also keeps the multistart statistics (:func:`multistart_statistics`)."""

    multistart: dict = field(default_factory=dict)


# ---- the families ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class CompressorMLP(AbstractCompressorFamily):
    """One-hidden-layer MLP (speed, flow) -> (pressure ratio, efficiency), Model II (module docstring).

    Options: ``hidden`` neurons (2–5; 4 gives 22 coefficients), ``activation`` (``"tanh"`` or
    ``"sigmoid"``), ``n_starts`` (multistart, one vmapped batch), ``seed``, ``physics_weight`` (0: Moraal's
    plain network; > 0: the physics penalties of :mod:`jturbo.compressor.physics`), ``penalised_multistart``
    (with penalties: False (default) polishes the plain multistart's best starts; True penalises every
    start, ~40x slower, for statistics of penalised starts), ``efficiency_weight``, ``method`` (``"lm"`` or
    ``"adam"``), ``max_steps`` (per start; Adam needs thousands), ``rtol`` (relative cost decrease that ends
    a start).
    """

    hidden: int = 4
    activation: str = "tanh"
    n_starts: int = 256
    seed: int = 0
    physics_weight: float = 0.0
    penalised_multistart: bool = False
    efficiency_weight: float | None = None
    method: str = "lm"
    max_steps: int = 300
    rtol: float = 1e-5

    name: ClassVar[str] = "mlp"
    directions: ClassVar[tuple[str, ...]] = ("II",)
    predicts_efficiency: ClassVar[bool] = True
    native_physics: ClassVar[bool] = True
    n_outputs: ClassVar[int] = 2
    description: ClassVar[str] = ("MLP (Moraal M38-M39): (speed, flow) -> (pressure ratio, efficiency) in one "
                                  "tanh network, multistart of 256 starts in one vmapped LM batch, optional "
                                  "physics penalties on virtual points")

    def __post_init__(self):
        if not 1 <= int(self.hidden) <= 16:
            raise FamilyError(f"{self.name}: hidden must be between 1 and 16 neurons, got {self.hidden!r}")
        if self.activation not in ACTIVATIONS:
            raise FamilyError(f"{self.name}: activation must be one of {', '.join(ACTIVATIONS)}, "
                              f"not {self.activation!r}")
        if self.method not in METHODS:
            raise FamilyError(f"{self.name}: method must be one of {', '.join(METHODS)}, not {self.method!r}")
        if int(self.n_starts) < 1:
            raise FamilyError(f"{self.name}: n_starts must be >= 1, got {self.n_starts!r}")
        if self.efficiency_weight is not None and not (
                np.isfinite(float(self.efficiency_weight)) and float(self.efficiency_weight) > 0.0):
            raise FamilyError(f"{self.name}: efficiency_weight must be None (balanced) or a finite number > 0, "
                              f"got {self.efficiency_weight!r}")
        w = float(self.physics_weight)
        if not (np.isfinite(w) and w >= 0.0):
            raise FamilyError(f"{self.name}: physics_weight must be a finite number >= 0, got {self.physics_weight!r}")

    # ---- pure model -----------------------------------------------------------------------------
    def pressure_ratio(self, params, scales, speed, mass_flow):
        """Pi = (1 + h)^(gamma / (gamma - 1)), h = h_ref (N / N_ref)^2 y_0 (module docstring)."""
        return pr_and_eff(params["flow"], speed, mass_flow, self.activation)[0]

    def efficiency(self, params, scales, speed, mass_flow):
        """eta = e + (1 - 2 e) soft_unit(y_1) (module docstring)."""
        return eta_of(pr_and_eff(params["flow"], speed, mass_flow, self.activation)[1])

    def flow_limits(self, params, scales, speed):
        """(0, c0 + c1 N): the affine line end of :mod:`jturbo.compressor.physics` (a black box has no choke)."""
        c = params["flow"]["line_end"]
        return jnp.zeros_like(speed), c[0] + c[1] * speed

    # ---- set-up ---------------------------------------------------------------------------------
    def _refs(self, m: CompressorMap) -> np.ndarray:
        return np.array([float(np.max(m.line_speeds)), float(np.max(m.mass_flow)), float(np.max(m.pressure_ratio))])

    def _b2(self, m: CompressorMap, ref) -> np.ndarray:
        e = (GAMMA - 1.0) / GAMMA
        head = (np.asarray(m.pressure_ratio) ** e - 1.0) / (ref[2] ** e - 1.0)
        y0 = float(np.mean(head / (np.asarray(m.speed) / ref[0]) ** 2))
        eff = np.asarray(m.efficiency, float) if m.efficiency is not None else np.zeros(1)
        return np.array([y0, float(np.mean(eff[eff > 0])) if np.any(eff > 0) else 0.5])

    def init_params(self, m: CompressorMap, scales: Scales) -> dict:
        """Seeded Glorot-uniform network, output biases at the data means, data-derived constants."""
        net = glorot(np.random.default_rng(int(self.seed)), 2, int(self.hidden), self.n_outputs)
        ref = self._refs(m)
        net["b2"] = self._b2(m, ref)
        net["ref"] = ref
        net["line_end"] = np.asarray(physics.line_end_coefficients(m))
        return {"flow": net, "eff": {}}

    def start_bounds(self, p0: dict) -> tuple[dict, dict]:
        """Uniform start ranges: Glorot ranges for the weights, +-1 for b1, +-0.3 around b2; constants fixed."""
        net = p0["flow"]
        d, h = net["W1"].shape
        n_out = net["W2"].shape[1]
        l1, l2 = np.sqrt(6.0 / (d + h)), np.sqrt(6.0 / (h + n_out))
        b2 = np.asarray(net["b2"])
        lo = {"W1": -l1, "b1": -1.0, "W2": -l2, "b2": b2 - 0.3, "ref": net["ref"], "line_end": net["line_end"]}
        hi = {"W1": l1, "b1": 1.0, "W2": l2, "b2": b2 + 0.3, "ref": net["ref"], "line_end": net["line_end"]}
        return lo, hi

    @staticmethod
    def free_mask(flow: dict) -> dict:
        return {k: (k not in ("ref", "line_end")) for k in flow}

    def _grid(self, m):
        return physics.virtual_grid(m, None, n_speeds=MLP_GRID_SPEEDS, n_flow=MLP_GRID_FLOWS)

    def _balance_weight(self, m, data, summary, costs, w0, free, lsq):
        """Tolerance-balanced efficiency weight (module docstring): the ``BALANCE_STARTS`` best distinct starts
        refitted at every weight ``w0 x BALANCE_FACTORS`` in one batch; the lane with the smallest
        ``max(PR RMS / PR_TOLERANCE, eff RMS / EFF_TOLERANCE)`` wins. Returns (result, weight, info)."""
        from jturbo.fitting import fit_batch

        picked = _distinct_best(costs, BALANCE_STARTS)
        weights = [w0 * f for f in BALANCE_FACTORS]
        lanes = [(i, w) for w in weights for i in picked]
        p_batch = jax.tree_util.tree_map(lambda *a: np.stack(a), *[summary.batch[i].params for i, _ in lanes])
        d_batch = {k: np.stack([np.asarray(_padded(m, w)[k]) for _, w in lanes]) for k in data}
        batch = fit_batch(_RESIDUALS[("II", False, self.activation)], p_batch, d_batch, free=free,
                          method=self.method, max_steps=self.max_steps, covariance=False, **lsq)
        n, size = m.n_points, len(np.asarray(data["w"]))
        res = np.asarray(batch.residuals, float)
        eff_mask = np.asarray(m.efficiency) > 0
        pr_rms = np.sqrt(np.mean(res[:, :n] ** 2, axis=1))
        lane_w = np.array([w for _, w in lanes])
        eff_rms = np.sqrt(np.mean((res[:, size: size + n][:, eff_mask] / lane_w[:, None]) ** 2, axis=1))
        score = np.maximum(pr_rms / PR_TOLERANCE, eff_rms / EFF_TOLERANCE)
        score = np.where(np.isfinite(score) & np.isfinite(np.asarray(batch.cost, float)), score, np.inf)
        k = int(np.argmin(score))
        info = {"weights": lane_w, "starts": np.array([i for i, _ in lanes]), "costs": np.asarray(batch.cost, float),
                "pr_rms_pct": 100.0 * pr_rms,
                "eff_rms_pts": 100.0 * eff_rms, "score": score, "best": k, "weight": float(lane_w[k]),
                "criterion": f"min max(PR RMS / {100 * PR_TOLERANCE:g} %, efficiency RMS / "
                             f"{100 * EFF_TOLERANCE:g} points)", "timings": dict(batch.timings)}
        return batch[k], float(lane_w[k]), info

    def _physics_polish(self, m, data, summary, costs, weight, direction, free, lsq, first=None):
        """The ``POLISH_STARTS`` lowest-cost distinct starts of the plain multistart, refitted with the
        physics penalties in one batch (``fit_batch``); the lowest penalised cost wins."""
        from jturbo.fitting import fit_batch

        picked = _distinct_best(costs, POLISH_STARTS)
        starts = [summary.batch[i].params for i in picked]
        if first is not None:  # the weight-balanced winner replaces the first lane
            starts[0] = first
        p_batch = jax.tree_util.tree_map(lambda *a: np.stack(a), *starts)
        data = dict(data, grid=self._grid(m), weight=jnp.asarray(weight))
        batch = fit_batch(_RESIDUALS[(direction, True, self.activation)], p_batch, data, data_in_axes=None,
                          free=free, method=self.method, max_steps=POLISH_STEPS, covariance=False, **lsq)
        pc = np.where(np.isfinite(batch.cost), batch.cost, np.inf)
        k = int(np.argmin(pc))
        n_data = 2 * len(np.asarray(data["w"])) if direction == "II" else len(np.asarray(data["w"]))
        res = np.asarray(batch.residuals, float)
        info = {"starts": picked, "costs": np.asarray(batch.cost, float),
                "penalty_costs": 0.5 * np.sum(res[:, n_data:] ** 2, axis=1),
                "converged": np.asarray(batch.converged, bool), "best": k, "weight": weight,
                "timings": dict(batch.timings)}
        return batch[k], info

    # ---- fit ------------------------------------------------------------------------------------
    def fit(self, m: CompressorMap, direction: str = "II", *, physics_weight: float | None = None,
            max_steps: int | None = None, n_starts: int | None = None, **lsq) -> MLPFit:
        """Multistart fit (module docstring); options override the family's fields for this fit."""
        from jturbo.fitting import least_squares, multistart

        direction = self.check_direction(direction)
        weight = float(self.physics_weight if physics_weight is None else physics_weight)
        if not (np.isfinite(weight) and weight >= 0.0):
            raise FamilyError(f"{self.name}: physics_weight must be a finite number >= 0, got {physics_weight!r}")
        n_starts = int(self.n_starts if n_starts is None else n_starts)
        default_steps = self.max_steps if self.method == "lm" else max(self.max_steps, 3000)
        max_steps = int(default_steps if max_steps is None else max_steps)
        scales, nominal = scales_for(m)
        notes = []
        if self.n_outputs == 2 and (m.efficiency is None or not np.any(np.asarray(m.efficiency) > 0)):
            notes.append(f"{self.name}: no efficiency data; the efficiency output is unconstrained by data")
        has_eff = self.n_outputs == 2 and m.efficiency is not None and bool(np.any(np.asarray(m.efficiency) > 0))
        balance = self.efficiency_weight is None and has_eff and direction == "II"
        eff_w = PR_TOLERANCE / EFF_TOLERANCE if self.efficiency_weight is None else float(self.efficiency_weight)
        data = {k: jnp.asarray(v) for k, v in _padded(m, eff_w).items()}
        penalised = weight > 0.0
        p0 = self.init_params(m, scales)
        free = self.free_mask(p0["flow"])
        lsq.setdefault("rtol", self.rtol)
        all_penalised = penalised and bool(self.penalised_multistart)
        data_ms = dict(data, grid=self._grid(m), weight=jnp.asarray(weight)) if all_penalised else data
        best, summary = multistart(_RESIDUALS[(direction, all_penalised, self.activation)], p0["flow"], data_ms,
                                   n_starts=n_starts, seed=int(self.seed), bounds=self.start_bounds(p0), free=free,
                                   method=self.method, max_steps=max_steps, covariance=False, **lsq)
        costs = np.where(np.isfinite(summary.costs), summary.costs, np.inf)
        if np.isfinite(costs).any() and costs.min() < costs[summary.best_index]:
            # the engine prefers converged starts; a network start stopped by max_steps at a lower cost wins
            summary.best_index = int(np.argmin(costs))
            best = summary.batch[summary.best_index]
        stats = _statistics(summary, m, direction, self.n_outputs == 2 and m.efficiency is not None,
                            eff_w)
        stats["penalised_multistart"] = all_penalised
        stats["efficiency_weight_start"] = eff_w
        stats["best_start_params"] = jax.tree_util.tree_map(lambda a: np.asarray(a, float), best.params)
        if balance and not all_penalised:
            best, eff_w, stats["balance"] = self._balance_weight(m, data, summary, costs, eff_w, free, lsq)
            data = {k: jnp.asarray(v) for k, v in _padded(m, eff_w).items()}
        stats["efficiency_weight"] = eff_w
        if penalised:
            if not all_penalised:
                best, stats["physics"] = self._physics_polish(m, data, summary, costs, weight, direction, free, lsq,
                                                              first=best.params if "balance" in stats else None)
            residual, data = _RESIDUALS[(direction, True, self.activation)], dict(
                data, grid=self._grid(m), weight=jnp.asarray(weight))
        else:
            residual = _RESIDUALS[(direction, False, self.activation)]
        if not bool(best.converged) and self.method == "lm":
            # the winner alone continues to convergence (one start: cheap); keep it only if it is not worse
            more = least_squares(residual, best.params, data, free=free, max_steps=FINAL_STEPS, covariance=False, **lsq)
            if np.isfinite(more.cost) and more.cost <= best.cost:
                best = more
        flow = jax.tree_util.tree_map(lambda a: np.asarray(a, float), best.params)
        params = {"flow": flow, "eff": {}}
        nan = jax.tree_util.tree_map(lambda a: np.full(np.shape(a), np.nan), params)
        notes.append(f"{self.name}: {n_coefficients(self.hidden, self.n_outputs)} coefficients, {self.activation}; "
                     f"{stats['n_starts']} starts, best cost {stats['cost_quantiles']['min']:.4g}, median "
                     f"{stats['cost_quantiles']['median']:.4g}; {stats['success_fraction']:.1%} succeed "
                     f"({stats['success_criterion']}), {stats['acceptable_fraction']:.1%} acceptable "
                     f"({stats['acceptable_criterion']}), {stats['converged_fraction']:.1%} converged")
        if "balance" in stats:
            b = stats["balance"]
            notes.append(f"{self.name}: efficiency weight {eff_w:.3g} chosen from {len(BALANCE_FACTORS)} weights "
                         f"({b['criterion']}; multistart at {stats['efficiency_weight_start']:.3g})")
        if penalised:
            notes.append(f"{self.name}: physics penalties (spec 02 §2.8) on virtual points, physics_weight = {weight:g}")
        if not bool(best.converged):
            notes.append(f"{self.name}: the best start did NOT converge ({best.termination}: {best.message})")
        fit = MLPFit(self, params, scales, direction, {"flow": best}, nominal, notes=notes, map_name=m.meta.name,
                     param_std=nan, efficiency_fitted=self.n_outputs == 2 and m.efficiency is not None
                     and bool(np.any(np.asarray(m.efficiency) > 0)), multistart=stats)
        if nominal:
            fit.notes.insert(0, "nominal scales used (map lacks them): " + ", ".join(nominal))
        return fit


@dataclass(frozen=True)
class CompressorMLPModel1(CompressorMLP):
    """One-hidden-layer MLP (speed, pressure ratio) -> flow, Model I (module docstring); no efficiency.

    Moraal found Model I networks "practically impossible" to train; ``physics_weight > 0`` adds the
    Model I form of the §2.8 penalties (:func:`model1_penalties`). Options as :class:`CompressorMLP`.
    """

    name: ClassVar[str] = "mlp_model1"
    directions: ClassVar[tuple[str, ...]] = ("I",)
    predicts_efficiency: ClassVar[bool] = False
    n_outputs: ClassVar[int] = 1
    description: ClassVar[str] = ("MLP (Moraal M38-M39) Model I: (speed, pressure ratio) -> flow, multistart, "
                                  "optional Model I physics penalties")

    def pressure_ratio(self, params, scales, speed, mass_flow):
        return AbstractCompressorFamily.pressure_ratio(self, params, scales, speed, mass_flow)

    def efficiency(self, params, scales, speed, mass_flow):
        return AbstractCompressorFamily.efficiency(self, params, scales, speed, mass_flow)

    def mass_flow(self, params, scales, speed, pressure_ratio):
        """m = m_ref y_0 (module docstring)."""
        return flow_of(params["flow"], speed, pressure_ratio, self.activation)

    def _b2(self, m: CompressorMap, ref) -> np.ndarray:
        return np.array([float(np.mean(m.mass_flow)) / ref[1]])

    def _grid(self, m):
        return model1_grid(m)

    def fit(self, m: CompressorMap, direction: str = "I", **options) -> MLPFit:
        return CompressorMLP.fit(self, m, direction, **options)


def _distinct_best(costs, k: int) -> list[int]:
    """Indices of the ``k`` lowest finite costs that differ by more than 1e-6 relative (padded with the last
    to exactly ``k``: a fixed batch size, one compilation)."""
    order = np.argsort(costs)
    picked: list[int] = []
    for i in order:
        if not np.isfinite(costs[i]):
            break
        if all(abs(costs[i] - costs[j]) > 1e-6 * costs[j] for j in picked):
            picked.append(int(i))
        if len(picked) == k:
            break
    picked = picked or [int(order[0])]
    return picked + [picked[-1]] * (k - len(picked))


# ---- statistics ---------------------------------------------------------------------------------
def _statistics(summary, m: CompressorMap, direction: str, with_eff: bool, efficiency_weight: float = 1.0) -> dict:
    """Statistics of a plain multistart (see :func:`multistart_statistics`)."""
    n = m.n_points
    res = np.asarray(summary.batch.residuals, float)
    costs = np.asarray(summary.costs, float)
    finite = np.isfinite(costs)
    rms_main = np.sqrt(np.mean(res[:, :n] ** 2, axis=1))
    if direction == "II":
        crit = f"pressure-ratio RMS <= {100 * SUCCESS_PR_RMS:g} %"
        acceptable = rms_main <= SUCCESS_PR_RMS
        rms_eff = np.full(costs.size, np.nan)
        if with_eff:
            size = res.shape[1] // 2
            e = res[:, size: size + n][:, np.asarray(m.efficiency) > 0] / efficiency_weight
            if e.shape[1]:
                rms_eff = np.sqrt(np.mean(e**2, axis=1))
                acceptable &= rms_eff <= SUCCESS_EFF_RMS
                crit += f" and efficiency RMS <= {100 * SUCCESS_EFF_RMS:g} points"
    else:
        crit = f"flow RMS <= {100 * SUCCESS_FLOW_RMS:g} %"
        acceptable = rms_main <= SUCCESS_FLOW_RMS
        rms_eff = np.full(costs.size, np.nan)
    acceptable &= finite
    best = float(np.min(costs[finite])) if finite.any() else np.nan
    success = finite & (costs <= (1.0 + SUCCESS_RTOL) * best)
    fin = costs[finite]
    q = np.quantile(fin, [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0]) if fin.size else np.full(7, np.nan)
    return {
        "n_starts": int(costs.size),
        "costs": costs,
        "converged": np.asarray(summary.converged, bool),
        "rms_main_pct": 100.0 * rms_main,
        "rms_efficiency_pct": 100.0 * rms_eff,
        "converged_fraction": float(np.mean(summary.converged)),
        "success": success,
        "success_fraction": float(np.mean(success)),
        "success_criterion": f"final cost within {100 * SUCCESS_RTOL:g} % of the best start's",
        "acceptable": acceptable,
        "acceptable_fraction": float(np.mean(acceptable)),
        "acceptable_criterion": crit,
        "cost_quantiles": dict(zip(("min", "p10", "p25", "median", "p75", "p90", "max"), q.tolist())),
        "best_index": int(summary.best_index),
        "timings": dict(summary.batch.timings),
    }


def multistart_statistics(fit_or_map, family: str = "mlp", **options) -> dict:
    """The multistart statistics of an MLP fit (or of a fresh fit of the map ``fit_or_map``).

    Returns ``{"n_starts", "costs" (every start's final cost), "converged" (per start), "rms_main_pct"
    (per start: in-map RMS of the predicted variable, %), "rms_efficiency_pct" (points; NaN without
    efficiency), "converged_fraction", "success" / "success_fraction" / "success_criterion" (final cost within
    ``SUCCESS_RTOL`` of the best), "acceptable" / "acceptable_fraction" / "acceptable_criterion" (in-map RMS
    within the acceptance tolerances), "cost_quantiles" (min, p10, p25, median, p75, p90, max),
    "best_index", "best_start_params" (the winning start's parameters as the batch left them, before it
    continued alone), "penalised_multistart", "timings"}``, and with ``physics_weight > 0`` also ``"physics"``: ``{"starts" (the
    polished start indices), "costs", "penalty_costs", "converged", "best", "weight", "timings"}``.
    """
    if isinstance(fit_or_map, MLPFit):
        return fit_or_map.multistart
    if isinstance(fit_or_map, CompressorFit):
        raise FamilyError(f"multistart statistics: the '{fit_or_map.family.name}' fit is not an MLP multistart fit")
    from jturbo.api import fit as api_fit

    return api_fit(fit_or_map, family=family, **options).multistart

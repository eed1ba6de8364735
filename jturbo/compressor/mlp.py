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
    eta = e + (1 - 2 e) soft_unit(y_1)             (soft_unit: a smooth map onto (0, 1), jturbo.guards;
                                                      e = EFF_FLOOR = 1e-9 keeps eta strictly inside (0, 1)
                                                      where soft_unit underflows to 0 far outside the map)

so Pi -> 1 at standstill for every network (§2.8 item 1 holds by construction) and the first output is a
head coefficient (spec 01 §1.4). These normalisations are fixed, data-derived maps, not coefficients.
3 neurons: 17 coefficients, 4 (the default): 22 — Moraal's two networks.

The efficiency residual is weighted by w (one efficiency point weighs like w % of pressure-ratio error). The
joint network trades the two errors off, so w decides where on that trade-off the fit lands. Default
``efficiency_weight=None``: **the starts are spread over weights** and the selection is by the acceptance
tolerances, not by cost: start i is fitted at ``w_i = w0 WEIGHT_FACTORS[i mod 13]``, ``w0 = PR_TOLERANCE /
EFF_TOLERANCE`` (0.5 % : 1.5 points = 1/3, the in-map accuracy asked of a map model) and ``WEIGHT_FACTORS =
2^(k/4)``, k = -8 ... 4 (0.25 ... 2), so every weight gets its own ~30 starts; the winner is the start with
the smallest **tolerance score** ``max(PR RMS / PR_TOLERANCE, efficiency RMS / EFF_TOLERANCE)`` (the weight
is chosen per map by a stated criterion). A number fixes w for every start (selection by the same score).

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
every mapped point, plus (Model II) w x the efficiency error in fractions. Multistart (method ``"lm"``, the
default): ``n_starts`` (default 384) deterministic starts — start 0 the seeded Glorot-uniform initialisation,
the others uniform in the Glorot ranges (biases b1 in +-1, b2 +-0.3 around the data mean) — solved by the
engine's Levenberg–Marquardt step (:mod:`jturbo.fitting.levenberg_marquardt`) in ONE vmapped, compiled
program (:mod:`jturbo.compressor.mlp_lm`: analytic network Jacobian) with
**successive halving**: all starts run ``max_steps / 8`` steps (default max_steps 240: 30); the quarter
with the smallest tolerance score continues ``max_steps / 4`` more (60), the best sixteenth of the starts
``5 max_steps / 8`` more (150), and the best of those alone up to ``FINAL_STEPS`` (3000) more, to
convergence. Each continuing start keeps its LM state. One compiled
program per (starts, point bucket, network), so the lab's fits of a map share it. About 30 starts per
weight are needed to reach the best basin reliably. Model I uses the same program with
the score flow RMS / ``SUCCESS_FLOW_RMS``.
``method="adam"`` (Adam, optax) and ``penalised_multistart=True`` use the engine's
:func:`jturbo.fitting.multistart` at the fixed weight w (w0 by default, no spreading), lowest final cost
wins.

Physics (``physics_weight > 0``): the ``POLISH_STARTS`` (4) best-scored distinct starts of the plain
multistart (the winner first) are refitted in one batch (:func:`jturbo.fitting.fit_batch`, ``POLISH_STEPS``
steps) at the winner's weight with ``physics_weight`` x the virtual-point penalties added, on a grid of
``MLP_GRID_SPEEDS`` x ``MLP_GRID_FLOWS`` points (denser than the default: between grid speeds a network
can still cross or rise); the lowest penalised cost wins and continues alone to convergence (the penalties'
pressure ratio has an analytic derivative, :mod:`jturbo.compressor.mlp_polish`).
Model II uses penalties 1–6 of :func:`jturbo.compressor.physics.penalty_residuals` (the efficiency penalty
is left out, see :func:`_penalties_ii`); Model I states the requirements through the Model I network
(:func:`model1_penalties`). ``penalised_multistart=True`` penalises all starts instead (far slower); the
statistics are then those of the penalised starts.

Statistics (:func:`multistart_statistics`): every start's state **when it stopped** — the end of the last
halving stage it took part in (``stage``; ``n_steps``; ``fully_run``: it ran every batch stage, i.e. was
among the best sixteenth) — with its final cost at its own weight (``costs``, ``weights``), tolerance score
(``scores``) and in-map RMS. A start *succeeds* when its score is within ``SUCCESS_RTOL`` (10 %) of the best
start's (it reached the best basin: Moraal's "acceptable" starts; a start stopped after stage 1 counts as
not having succeeded unless it already had), and is *acceptable* when its in-map errors meet the
acceptance tolerances (Model II: pressure-ratio RMS <= ``SUCCESS_PR_RMS`` = 0.5 % and efficiency RMS <=
``SUCCESS_EFF_RMS`` = 1.5 points; Model I: flow RMS <= ``SUCCESS_FLOW_RMS`` = 2 %). ``cost_quantiles``
are over all starts as they stopped (mixed budgets and weights), ``cost_quantiles_fully_run`` over the
fully-run ones, ``score_quantiles`` over the (weight-independent) scores.
A network has no meaningful parameter covariance (hidden-unit symmetries): standard errors are NaN.

Measured accuracy, timings and the procedures this one replaced: docs/notes/compressor_mlp.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import mlp_lm, mlp_polish, mlp_search, physics
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError, PhysicsPenalty
from jturbo.compressor.mlp_network import (  # noqa: F401  (the network, re-exported)
    EFF_FLOOR,
    GAMMA,
    HEAD_FLOOR,
    MLP_BUCKETS,
    _act,
    _padded,
    _positive,
    _u2,
    eta_of,
    line_end,
    n_coefficients,
    network,
    pr_and_eff,
)
from jturbo.compressor.registry import get_family
from jturbo.compressor.scales import Scales, scales_for
from jturbo.family import NO_PENALTY
from jturbo.io import read_map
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
#: the multistart's efficiency weights, multiples of w0 (module docstring): 0.25 ... 2 in steps of 2^(1/4)
WEIGHT_FACTORS = tuple(float(2.0 ** (k / 4)) for k in range(-8, 5))
#: successive halving (module docstring): the batch stages' steps as fractions of ``max_steps``, and the
#: fraction of the starts that continues into stages 2 and 3
HALVING_STEP_FRACTIONS = (1 / 8, 1 / 4, 5 / 8)
HALVING_KEEP = (1 / 4, 1 / 16)
def halving_steps(max_steps: int) -> tuple[int, ...]:
    """Steps of the batch stages: ``max_steps`` split by ``HALVING_STEP_FRACTIONS`` (each >= 1)."""
    return tuple(max(1, int(round(f * int(max_steps)))) for f in HALVING_STEP_FRACTIONS)


def _data_residual_ii(flow, data, activation):
    pr, y_eta = jax.vmap(lambda s, q: pr_and_eff(flow, s, q, activation))(data["speed"], data["mass_flow"])
    r_pr = (pr / data["pressure_ratio"] - 1.0) * data["w"]
    r_eff = (eta_of(y_eta) - data["efficiency"]) * data["w_eff"]
    return jnp.concatenate([r_pr, r_eff])


def _penalties_ii(flow, grid, activation, pr_fn=None):
    """Penalties 1–6 of :mod:`jturbo.compressor.physics` on the pressure ratio, plus a surge-branch start:
    ``relu(Pi(N, 0) - Pi(N, m_1)) / max(Pi, 1)`` with m_1 the first grid flow of each line, i.e. each line
    leaves zero flow flat or rising (spec 02 §2.7: zero derivative at the zero-flow build-up point), so
    with the unimodal rule it rises to its top and then falls. Without it a network line whose zero-flow
    pressure ratio is its maximum can dip and rise again between two grid speeds, where no penalty sees it.

    The efficiency penalty (7) is left out: :func:`eta_of` keeps eta inside (0, 1) everywhere by
    construction (§2.8 item 5), and the penalty's pull on extrapolated efficiencies near the guard's floor
    costs in-map efficiency error through the hidden neurons both outputs share."""

    def pr(s, q):
        if pr_fn is not None:
            return pr_fn(flow, s, q, activation)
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


def _polish_residual_ii(flow, data, activation):
    return jnp.concatenate([_data_residual_ii(flow, data, activation),
                            data["weight"] * _penalties_ii(flow, data["grid"], activation, mlp_polish.pressure_ratio)])


def residual_ii_polish_tanh(flow, data):
    """:func:`residual_ii_physics_tanh` with the penalties' pressure ratio of :mod:`jturbo.compressor.mlp_polish`
    (same values; analytic derivative in the network coefficients only, ``ref``/``line_end`` held fixed)."""
    return _polish_residual_ii(flow, data, "tanh")


def residual_ii_polish_sigmoid(flow, data):
    return _polish_residual_ii(flow, data, "sigmoid")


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
#: the residuals of the physics polish (coefficients free, ``ref``/``line_end`` fixed: analytic JVP for Model II)
_POLISH_RESIDUALS = {**_RESIDUALS, ("II", True, "tanh"): residual_ii_polish_tanh,
                     ("II", True, "sigmoid"): residual_ii_polish_sigmoid}


# ---- set-up helpers -------------------------------------------------------------------------------
def glorot(rng, d: int, hidden: int, n_out: int) -> dict:
    """Glorot-uniform weights, zero biases (numpy)."""
    l1, l2 = np.sqrt(6.0 / (d + hidden)), np.sqrt(6.0 / (hidden + n_out))
    return {"W1": rng.uniform(-l1, l1, (d, hidden)), "b1": np.zeros(hidden),
            "W2": rng.uniform(-l2, l2, (hidden, n_out)), "b2": np.zeros(n_out)}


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
    ``"adam"``), ``max_steps`` (LM: the batch steps of a start that runs every halving stage, split 1:2:5
    over the stages; Adam: per start, it needs thousands), ``rtol`` (relative cost decrease that ends a start).
    """

    hidden: int = 4
    activation: str = "tanh"
    n_starts: int = 384
    seed: int = 0
    physics_weight: float = 0.0
    penalised_multistart: bool = False
    efficiency_weight: float | None = None
    method: str = "lm"
    max_steps: int = 240
    rtol: float = 1e-5

    name: ClassVar[str] = "mlp"
    directions: ClassVar[tuple[str, ...]] = ("II",)
    predicts_efficiency: ClassVar[bool] = True
    relative_cost: ClassVar[float] = 6.0
    n_outputs: ClassVar[int] = 2
    description: ClassVar[str] = ("MLP (Moraal M38-M39): (speed, flow) -> (pressure ratio, efficiency) in one "
                                  "tanh network, multistart of 384 starts over 13 efficiency weights in one "
                                  "compiled LM program with successive halving, optional physics penalties on "
                                  "virtual points")

    memory_reason: ClassVar[str] = ("the multistart trains n_starts networks on every point at once; fewer "
                                    "n_starts need proportionally less")
    #: XLA's temporary buffers of the compiled halving multistart per point and start [bytes], by number of
    #: outputs (``memory_analysis()``: 640-670 for 2 outputs, 410-420 for 1 at 240-960 points, 384 starts,
    #: 4 neurons, jaxlib 0.10.2 CPU; docs/notes/fit_memory.md); scaled by the neurons for other sizes
    BYTES_PER_POINT_START: ClassVar[dict] = {2: 700.0, 1: 450.0}

    def fit_memory_bytes(self, n_points: int, n_lines: int) -> float:
        """Estimated peak memory of :meth:`fit` [bytes] (:mod:`jturbo.resources`): the multistart batch,
        ``n_starts x n_points`` x :data:`BYTES_PER_POINT_START` (x hidden / 4)."""
        per = self.BYTES_PER_POINT_START[self.n_outputs] * max(1.0, int(self.hidden) / 4.0)
        return per * int(self.n_starts) * int(n_points)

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

    def _theta_bounds(self, p0: dict) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start_bounds` of the coefficients as flat vectors (:mod:`jturbo.compressor.mlp_lm` layout)."""
        net = p0["flow"]

        def flat(b):
            return mlp_lm.join({k: np.broadcast_to(np.asarray(b[k], float), np.shape(net[k]))
                         for k in ("W1", "W2", "b1", "b2")})

        lo, hi = self.start_bounds(p0)
        return flat(lo), flat(hi)

    def _search(self, m, direction, p0, free, n_starts, max_steps, rtol, eff_w, spread):
        """The halving multistart (module docstring). Returns (winner FitResult, winner's weight, statistics)."""
        flow0 = p0["flow"]
        lo, hi = self._theta_bounds(p0)
        X0 = mlp_search.make_starts(mlp_lm.join(flow0), lo, hi, n_starts, int(self.seed))
        factors = np.asarray(WEIGHT_FACTORS if spread else (1.0,), float)
        lane_w = eff_w * factors[np.arange(n_starts) % factors.size]
        U, aux = mlp_search.point_data(m, direction, flow0, {"pr": PR_TOLERANCE, "eff": EFF_TOLERANCE,
                                                             "flow": SUCCESS_FLOW_RMS})
        stages = mlp_search.stages_for(n_starts, halving_steps(max_steps), HALVING_KEEP, FINAL_STEPS)
        shape = (2, int(self.hidden), self.n_outputs)
        lanes = mlp_search.halving_search(direction, shape, self.activation, X0, U, aux, lane_w, stages, rtol)
        k = int(lanes["final"][0])

        def params_of(i):
            net = mlp_lm.split(np.asarray(lanes["x"][i], float), *shape)
            return dict({key: np.asarray(v, float) for key, v in net.items()}, ref=np.asarray(flow0["ref"], float),
                        line_end=np.asarray(flow0["line_end"], float))

        n_eff = m.n_points + (int(aux["n_eff"]) if direction == "II" else 0)
        best = mlp_search.fit_result(params_of(k), free, lanes["x"][k], float(lanes["cost"][k]),
                                     lanes["residuals"][k], int(lanes["n_steps"][k]),
                                     int(lanes["termination_code"][k]), n_eff, lanes["timings"])
        stats = _halving_statistics(lanes, m, direction, direction == "II" and aux.get("n_eff", 0) > 0, lane_w,
                                    stages)
        stats["best_start_params"] = params_of(k)
        if spread:
            stats["balance"] = _weight_table(stats, float(lane_w[k]))
        order = [int(i) for i in np.argsort(np.where(np.isfinite(lanes["score"]), lanes["score"], np.inf))]
        order = [k] + [i for i in order if i != k]  # the winner first
        ranked = _distinct_best_scores(lanes["score"], order, POLISH_STARTS)
        stats["_ranked"] = (ranked, [params_of(i) for i in ranked])
        return best, float(lane_w[k]), stats

    def _physics_polish(self, m, data, starts, weight, direction, free, lsq):
        """The ``starts`` (the plain multistart's ``POLISH_STARTS`` best distinct starts, winner first),
        refitted with the physics penalties in one batch (``fit_batch``); the lowest penalised cost wins."""
        from jturbo.fitting import SolverOptions, fit_batch

        p_batch = jax.tree_util.tree_map(lambda *a: np.stack(a), *starts)
        data = dict(data, grid=self._grid(m), weight=jnp.asarray(weight))
        batch = fit_batch(_POLISH_RESIDUALS[(direction, True, self.activation)], p_batch, data, data_in_axes=None,
                          free=free, options=SolverOptions.from_keywords(method="lm", max_steps=POLISH_STEPS,
                                                                       covariance=False, **lsq))
        pc = np.where(np.isfinite(batch.cost), batch.cost, np.inf)
        k = int(np.argmin(pc))
        n_data = 2 * len(np.asarray(data["w"])) if direction == "II" else len(np.asarray(data["w"]))
        res = np.asarray(batch.residuals, float)
        info = {"costs": np.asarray(batch.cost, float),
                "penalty_costs": 0.5 * np.sum(res[:, n_data:] ** 2, axis=1),
                "converged": np.asarray(batch.converged, bool), "best": k, "weight": weight,
                "timings": dict(batch.timings)}
        return batch[k], info

    # ---- fit ------------------------------------------------------------------------------------
    def default_penalty(self) -> PhysicsPenalty:
        """The family's own ``physics_weight`` option."""
        return PhysicsPenalty(self.physics_weight)

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> MLPFit:
        """The plain multistart fit (no penalty)."""
        return self.fit_map(m, direction, NO_PENALTY, **options)

    def fit_map(self, m: CompressorMap, direction: str, penalty: PhysicsPenalty, *,
                max_steps: int | None = None, n_starts: int | None = None, **lsq) -> MLPFit:
        """Multistart fit (module docstring), ``penalty`` built into it; options override the family's
        fields for this fit."""
        from jturbo.fitting import SolverOptions, least_squares, multistart

        weight = penalty.weight
        n_starts = int(self.n_starts if n_starts is None else n_starts)
        if n_starts < 1:
            raise FamilyError(f"{self.name}: n_starts must be >= 1, got {n_starts!r}")
        default_steps = self.max_steps if self.method == "lm" else max(self.max_steps, 3000)
        max_steps = int(default_steps if max_steps is None else max_steps)
        scales, nominal = scales_for(m)
        notes = []
        has_eff = self.n_outputs == 2 and m.efficiency is not None and bool(np.any(np.asarray(m.efficiency) > 0))
        if self.n_outputs == 2 and not has_eff:
            notes.append(f"{self.name}: no efficiency data; the efficiency output is unconstrained by data")
        spread = self.efficiency_weight is None and has_eff and direction == "II"
        eff_w = PR_TOLERANCE / EFF_TOLERANCE if self.efficiency_weight is None else float(self.efficiency_weight)
        penalised = weight > 0.0
        p0 = self.init_params(m, scales)
        free = self.free_mask(p0["flow"])
        lsq.setdefault("rtol", self.rtol)
        all_penalised = penalised and bool(self.penalised_multistart)
        if self.method == "lm" and not all_penalised:
            best, eff_w, stats = self._search(m, direction, p0, free, n_starts, max_steps, float(lsq["rtol"]),
                                              eff_w, spread)
            ranked_idx, ranked = stats.pop("_ranked")
            stats["penalised_multistart"] = False
            data = {k: jnp.asarray(v) for k, v in _padded(m, eff_w).items()}
        else:
            # Adam, or every start penalised: the engine's multistart at the fixed weight (no spreading)
            spread = False
            data = {k: jnp.asarray(v) for k, v in _padded(m, eff_w).items()}
            data_ms = dict(data, grid=self._grid(m), weight=jnp.asarray(weight)) if all_penalised else data
            best, summary = multistart(_RESIDUALS[(direction, all_penalised, self.activation)], p0["flow"], data_ms,
                                       n_starts=n_starts, seed=int(self.seed), bounds=self.start_bounds(p0),
                                       free=free, options=SolverOptions.from_keywords(
                                           method=self.method, max_steps=max_steps, covariance=False, **lsq))
            costs = np.where(np.isfinite(summary.costs), summary.costs, np.inf)
            if np.isfinite(costs).any() and costs.min() < costs[summary.best_index]:
                # the engine prefers converged starts; a network start stopped by max_steps at a lower cost wins
                summary.best_index = int(np.argmin(costs))
                best = summary.batch[summary.best_index]
            stats = _statistics(summary, m, direction, has_eff, eff_w)
            stats["penalised_multistart"] = all_penalised
            stats["best_start_params"] = jax.tree_util.tree_map(lambda a: np.asarray(a, float), best.params)
            ranked_idx = _distinct_best(costs, POLISH_STARTS)
            ranked = [summary.batch[i].params for i in ranked_idx]
        stats["efficiency_weight_start"] = PR_TOLERANCE / EFF_TOLERANCE if self.efficiency_weight is None \
            else float(self.efficiency_weight)
        stats["efficiency_weight"] = eff_w
        if penalised:
            if not all_penalised:
                starts = [best.params] + list(ranked[1:])
                best, stats["physics"] = self._physics_polish(m, data, starts, weight, direction, free, lsq)
                stats["physics"]["starts"] = [stats["best_index"]] + [int(i) for i in ranked_idx[1:]]
            table = _RESIDUALS if all_penalised else _POLISH_RESIDUALS
            residual, data = table[(direction, True, self.activation)], dict(
                data, grid=self._grid(m), weight=jnp.asarray(weight))
        else:
            residual = _RESIDUALS[(direction, False, self.activation)]
        if not bool(best.converged) and self.method == "lm":
            # the winner alone continues to convergence (one start: cheap); keep it only if it is not worse
            more = least_squares(residual, best.params, data, free=free, options=SolverOptions.from_keywords(
                max_steps=FINAL_STEPS, covariance=False, **lsq))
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
        if spread:
            n_w = np.unique(stats["weights"]).size
            notes.append(f"{self.name}: efficiency weight {eff_w:.3g} chosen from {n_w} weights "
                         f"({stats['selection_criterion']}; weights {stats['efficiency_weight_start']:.3g} x "
                         f"{WEIGHT_FACTORS[0]:.3g} ... {WEIGHT_FACTORS[-1]:.3g})")
        if penalised:
            notes.append(f"{self.name}: physics penalties (spec 02 §2.8) on virtual points, physics_weight = {weight:g}")
        if not bool(best.converged):
            notes.append(f"{self.name}: the best start did NOT converge ({best.termination}: {best.message})")
        fit = MLPFit(self, params, scales, direction, {"flow": best}, nominal, notes=notes, map_name=m.meta.name,
                     param_std=nan, efficiency_fitted=has_eff, multistart=stats)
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
    default_direction: ClassVar[str] = "I"
    relative_cost: ClassVar[float] = 1.5
    #: the lab fits every family 11 times (in_map, the drop protocols and one fit per left-out line), so it
    #: runs 64 multistart starts per fit instead of the default 384 (~7 % of the starts reach the best
    #: basin on GT35V: 64 starts miss it with probability ~1 %)
    lab_options: ClassVar[Mapping[str, Any]] = MappingProxyType({"n_starts": 64})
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



def _distinct_best(costs, k: int) -> list[int]:
    """Indices of the ``k`` lowest finite costs that differ by more than 1e-6 relative (padded with the last
    to exactly ``k``: a fixed batch size, one compilation)."""
    return _distinct_best_scores(costs, np.argsort(costs), k)


def _distinct_best_scores(scores, order, k: int) -> list[int]:
    """The first ``k`` lanes of ``order`` (best score first) whose scores differ by more than 1e-6 relative."""
    picked: list[int] = []
    for i in order:
        if not np.isfinite(scores[i]):
            break
        if all(abs(scores[i] - scores[j]) > 1e-6 * scores[j] for j in picked):
            picked.append(int(i))
        if len(picked) == k:
            break
    picked = picked or [int(order[0])]
    return picked + [picked[-1]] * (k - len(picked))


def _weight_table(stats: dict, chosen: float) -> dict:
    """Per efficiency weight of the spread multistart: its best start (by score) and that start's errors."""
    weights = np.unique(stats["weights"])
    best = []
    for w in weights:
        idx = np.flatnonzero(stats["weights"] == w)
        sc = np.where(np.isfinite(stats["scores"][idx]), stats["scores"][idx], np.inf)
        best.append(int(idx[np.argmin(sc)]))
    best = np.asarray(best, int)
    return {"weights": weights, "best_start": best, "score": stats["scores"][best],
            "pr_rms_pct": stats["rms_main_pct"][best], "eff_rms_pct": stats["rms_efficiency_pct"][best],
            "weight": chosen, "criterion": stats["selection_criterion"]}


def _halving_statistics(lanes: dict, m: CompressorMap, direction: str, with_eff: bool, lane_w, stages) -> dict:
    """Statistics of the halving multistart (see :func:`multistart_statistics`)."""
    n = m.n_points
    res = np.asarray(lanes["residuals"], float)
    costs = np.asarray(lanes["cost"], float)
    scores = np.asarray(lanes["score"], float)
    finite = np.isfinite(costs) & np.isfinite(scores)
    rms_main = np.sqrt(np.mean(res[:, :n] ** 2, axis=1))
    rms_eff = np.full(costs.size, np.nan)
    if direction == "II":
        crit = f"pressure-ratio RMS <= {100 * SUCCESS_PR_RMS:g} %"
        acceptable = rms_main <= SUCCESS_PR_RMS
        if with_eff:
            size = res.shape[1] // 2
            eff_mask = np.asarray(m.efficiency) > 0
            e = res[:, size: size + n][:, eff_mask] / np.asarray(lane_w, float)[:, None]
            rms_eff = np.sqrt(np.mean(e**2, axis=1))
            acceptable &= rms_eff <= SUCCESS_EFF_RMS
            crit += f" and efficiency RMS <= {100 * SUCCESS_EFF_RMS:g} points"
        sel = (f"min max(PR RMS / {100 * PR_TOLERANCE:g} %, efficiency RMS / {100 * EFF_TOLERANCE:g} points)"
               if with_eff else f"min PR RMS / {100 * PR_TOLERANCE:g} %")
    else:
        crit = f"flow RMS <= {100 * SUCCESS_FLOW_RMS:g} %"
        acceptable = rms_main <= SUCCESS_FLOW_RMS
        sel = f"min flow RMS / {100 * SUCCESS_FLOW_RMS:g} %"
    acceptable &= finite
    best = float(np.min(scores[finite])) if finite.any() else np.nan
    success = finite & (scores <= (1.0 + SUCCESS_RTOL) * best)
    stage = np.asarray(lanes["stage"], int)
    fully = stage >= len(stages) - 2  # ran every batch stage
    from jturbo.fitting import termination

    conv = np.isin(np.asarray(lanes["termination_code"]), termination.CONVERGED)

    def quantiles(v):
        v = v[np.isfinite(v)]
        q = np.quantile(v, [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0]) if v.size else np.full(7, np.nan)
        return dict(zip(("min", "p10", "p25", "median", "p75", "p90", "max"), q.tolist()))

    return {
        "n_starts": int(costs.size),
        "costs": costs,
        "scores": scores,
        "weights": np.asarray(lane_w, float),
        "n_steps": np.asarray(lanes["n_steps"], int),
        "stage": stage,
        "fully_run": fully,
        "stages": [tuple(int(x) for x in s) for s in stages],
        "converged": conv,
        "rms_main_pct": 100.0 * rms_main,
        "rms_efficiency_pct": 100.0 * rms_eff,
        "converged_fraction": float(np.mean(conv)),
        "success": success,
        "success_fraction": float(np.mean(success)),
        "success_fraction_fully_run": float(np.mean(success[fully])),
        "success_criterion": f"tolerance score within {100 * SUCCESS_RTOL:g} % of the best start's",
        "acceptable": acceptable,
        "acceptable_fraction": float(np.mean(acceptable)),
        "acceptable_criterion": crit,
        "selection_criterion": sel,
        "cost_quantiles": quantiles(costs),
        "cost_quantiles_fully_run": quantiles(costs[fully]),
        "score_quantiles": quantiles(scores),
        "best_index": int(np.asarray(lanes["final"])[0]),
        "timings": dict(lanes["timings"]),
    }


def multistart_statistics(fit_or_map, family: str = "mlp", **options) -> dict:
    """The multistart statistics of an MLP fit (or of a fresh fit of the map ``fit_or_map``).

    Default (halving) multistart, per start (arrays of ``n_starts``), each as the start stopped (module
    docstring): ``"costs"`` (final cost at its own weight), ``"scores"`` (tolerance score), ``"weights"``
    (efficiency weight), ``"n_steps"``, ``"stage"`` (last halving stage it ran in), ``"fully_run"`` (ran every
    batch stage), ``"converged"``, ``"rms_main_pct"`` (in-map RMS of the predicted variable, %),
    ``"rms_efficiency_pct"`` (points; NaN without efficiency), ``"success"`` (score within ``SUCCESS_RTOL``
    of the best), ``"acceptable"`` (in-map RMS within the acceptance tolerances); and ``"n_starts"``,
    ``"stages"`` ((lanes, steps) per stage), ``"converged_fraction"``, ``"success_fraction"``,
    ``"success_fraction_fully_run"``, ``"success_criterion"``, ``"acceptable_fraction"``,
    ``"acceptable_criterion"``, ``"selection_criterion"``, ``"cost_quantiles"`` (min, p10, p25, median, p75,
    p90, max over all starts), ``"cost_quantiles_fully_run"``, ``"score_quantiles"``, ``"best_index"``,
    ``"best_start_params"`` (the winner's parameters as the multistart left it), ``"efficiency_weight_start"``
    (w0 or the fixed weight), ``"efficiency_weight"`` (the winner's), ``"penalised_multistart"``,
    ``"timings"``; with the weights spread also ``"balance"``: per weight (``"weights"``) its best start
    (``"best_start"``, ``"score"``, ``"pr_rms_pct"``, ``"eff_rms_pct"``), the chosen ``"weight"`` and the
    ``"criterion"``. The engine multistart (``method="adam"`` or ``penalised_multistart=True``) gives the
    same keys where they apply (no ``scores``/``weights``/``stage``; success: final cost within 10 % of the
    best). With ``physics_weight > 0`` also ``"physics"``: ``{"starts" (the polished start ranks),
    "costs", "penalty_costs", "converged", "best", "weight", "timings"}``.
    """
    if isinstance(fit_or_map, MLPFit):
        return fit_or_map.multistart
    if isinstance(fit_or_map, CompressorFit):
        raise FamilyError(f"multistart statistics: the '{fit_or_map.family.name}' fit is not an MLP multistart fit")
    m = read_map(fit_or_map) if isinstance(fit_or_map, (str, Path)) else fit_or_map
    fields = {f.name for f in dataclasses.fields(CompressorMLP)}
    fam = get_family(family, **{k: v for k, v in options.items() if k in fields})
    return fam.fit(m, **{k: v for k, v in options.items() if k not in fields}).multistart

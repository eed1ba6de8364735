"""Moving least squares (MLS) black box for compressor maps (thesis §2.4.1, spec 02 §2.1, (2.30)–(2.36)).

Model II (pressure ratio and efficiency from corrected speed and corrected flow). Each output is a
smooth trend times/plus an MLS correction approximated in the conformal coordinates of spec (2.35)–(2.36)
(:mod:`jturbo.compressor.mls_kernel`)::

    Pi(N, q)  = Pi_T(N, q) (1 + C_Pi(x)),   C_Pi  = MLS of e_i = Pi_i / Pi_T(x_i) - 1      (2.34)
    eta(N, q) = soft_unit(eta_T(N, q) + C_eta(x)),  C_eta = MLS of eta_i - eta_T(x_i)

with x = (N_rel, V_rel,trans). Why a trend: MLS "cannot extrapolate" (spec 02 §2.1). Outside the
support of the nodes the correction is exactly 0 (compact weights) and tends to it smoothly (the
regularisation and support-taper rule of :mod:`jturbo.compressor.mls_kernel`), so outside the data the
model *is* the trend — finite, bounded, C¹ — instead of garbage. The trends
(:mod:`jturbo.compressor.mls_trend`) are global and physically shaped:

- pressure ratio: by default (``trend="canova_similarity"``) the Canova grey-box flow model (spec
  (2.40)–(2.41), fitted by :func:`jturbo.compressor.rational_fit.fit_flow` with its pole constraints;
  Pi_T -> 1 at zero flow and speed) on and below the mapped speeds, blended C² within one line spacing
  above the top line into the similarity trend (head ~ N², flow over the affine line end; fitted by
  least squares of the relative error on all points), which carries the map upward (the Canova pole
  law cannot be continued there; :mod:`jturbo.compressor.mls_trend`). ``trend="mlp"``: the MLP family's
  Model II network (:class:`jturbo.compressor.mlp.CompressorMLP`, ``mlp_starts`` = 64 starts, as the lab
  runs the mlp family) fitted on the same points as the MLS (in the lab's protocols the whole family,
  network included, is refitted on each fold: no leakage), held fixed while the radii are chosen.
  Other alternatives: ``"canova"`` alone (coefficients frozen above the top mapped Mach number), ``"similarity"`` alone, an
  affinity-law head parabola (``"affinity"``), or ``"none"`` (Pi_T = 1: plain MLS of the measured
  values, Pi = 1 + MLS(Pi_i - 1) = MLS(Pi_i), (2.34) as printed, falling back to Pi = 1 where there is
  no data);
- efficiency: by default (``eff_trend="constant"``) the mean efficiency (so C_eta is MLS of the
  measured efficiencies, as in the thesis), a logistic of a quadratic in Phi (``"logistic"``), or, with
  ``trend="mlp"`` only, the efficiency output of the same network (``"mlp"``: the plain network's, also
  when its weights are refitted for the physics penalties of the pressure ratio).

Bounds of the correction (no silent wild value): the MLS value is passed through
:func:`jturbo.compressor.mls_kernel.bound_correction` (identity up to the largest node residual
magnitude E, smooth saturation at 2 E: a local polynomial through nearly coincident nodes with
different values — e.g. a vertical choke segment of a gas-turbine map — cannot blow up) and
``1 + C_Pi`` through a smooth floor at 0.05 (:func:`~jturbo.compressor.mls_kernel.positive_factor`).

Shape of the correction outside the data. Beyond the surge and choke sides of the data the correction
is held at its boundary value along each line (:func:`jturbo.compressor.mls_kernel.clamp_flow`), so
there the trend's shape rules (monotone branch, spec 02 §2.8 item 2). Across speed the correction fades
out (C²) within ``TAPER_BELOW`` = ``TAPER_ABOVE`` = 2 median line spacings below the lowest and above
the highest mapped line (:func:`jturbo.compressor.mls_kernel.speed_taper`); further out the model is the
trend alone.

Fitted quantities (spec 02 §2.1: "the weight function's support radius ... and optionally an anisotropic
scale per axis"):

1. the trend coefficients: least squares of the relative pressure-ratio error (efficiency: of the
   efficiency error) on all points (:func:`jturbo.fitting.least_squares`; the Canova trend by the
   Canova family's own constrained joint fit, the similarity trend of the default blend by its own
   least squares on all points, started from the linear solution for h / n²; its degree in speed is at
   most the number of lines - 1, :func:`jturbo.compressor.mls_trend.similarity_free`: two lines fix no
   quadratic speed law, and a free one extrapolated to pressure ratios of ~80 one spacing above such a
   map);
2. the anisotropic support radii (r_u, r_v) in (N_rel, V_rel,trans), log-parametrised, by minimising
   the differentiable leave-one-speed-line-out error: the prediction at each point uses only the
   nodes of the *other* speed lines (so it is exactly the LOSO error of the MLS stage with the trend
   held). Bounds (:func:`radius_bounds`): r_u from max(1.05 x median line spacing, 1.05 x largest
   line gap) to 30 x the median spacing; r_v from max(0.05, 1.5 x the largest gap between
   neighbouring points of a line) to 3; start 2 x spacing and 0.5 (clipped into the bounds). Maps
   with fewer than 3 speed lines keep the start radii.
3. with ``physics_weight > 0``: the pressure-ratio trend is refitted with the physics penalties of
   :mod:`jturbo.compressor.physics` (spec 02 §2.8) evaluated on the *whole* model (trend x (1 + MLS
   correction)) on that module's virtual grid; the residual vector is ``[relative trend error,
   physics_weight * penalties]``. Inside the data the MLS correction absorbs the trend change, so the
   in-map error hardly moves. Efficiency needs no penalty: it lies in (0, 1) by construction.
   ``physics_weight = 0`` is the plain fit. With the default trend only its Canova part is refitted: the
   grid ends at the top mapped speed, where the similarity part has weight 0 (freed, it made every such
   refit end rank-deficient, i.e. "not converged"). With ``trend="mlp"`` the refitted coefficients are the
   network's weights and biases (its data-derived constants ``ref``, ``line_end`` held) and the grid is
   ``PHYSICS_GRID_MLP`` = 80 speeds x 24 flows (as dense in speed as the MLP family's own penalty grid:
   between grid speeds a network can still rise or cross).

   With ``trend="mlp"`` use ``physics_weight >= 2``: at 1, two lines below the GT35V map touch near their
   line end (spec 02 §2.8 item 4). Known limitation: on maps whose measured lines peak right of their
   surge point, §2.8 item 2 (monotone branch) can fail left of the surge points, as the Canova trend has
   no surge branch (measured: docs/notes/compressor_mls.md).

Valid range. :meth:`MLS.flow_limits` ends each speed line where the trend head reaches zero
(Pi_T = 1; capped at 1.5 x the largest mapped flow). The model is defined and finite for every finite
input; :func:`extrapolating` says where it extrapolates (outside the data hull: speed outside the mapped
range, or flow outside [surge flow, choke flow] interpolated linearly between the measured lines, with
a tolerance of ``HULL_TOL`` = 1 % of the largest mapped flow), and
:func:`diagnostics` reports the support size and rank deficiency of the local systems.

Parameters (``CompressorFit.params``)::

    {"flow": {"trend": {"canova": {"k1", "k2", "k3"}, "similarity": (3, 3)} (default; one of them, or
                       (3, 2) affinity coefficients, or the MLP's flow parameters {"W1", "b1", "W2",
                       "b2", "ref", "line_end"}, for the other trends), "log_r": (2,),
              "ref": [N_top, q_max, alpha_min, alpha_max], "vbounds": [a_s, b_s, a_c, b_c],
              "mband": [a, b, n_min] (speed band of the trend, N_rel), "end": [e0, e1] (line end q_end),
              "uband": [u_min, u_max, h_below, h_above],
              "speed", "flow", "u", "v", "y", "mask": nodes (padded to a bucket size, mask 0),
              "hull": (L, 3) [line speed, min flow, max flow] (padded by repeating the top line)},
     "eff":  {"trend": (3, 2) logistic coefficients (``eff_trend="mlp"``: a copy of the plain network's
              flow parameters), "log_r": (2,), "y": node efficiencies,
              "mask": (P,) (1 where the map has an efficiency > 0)}}

Node arrays are padded to a bucket size (:data:`NODE_BUCKETS`) so that every map up to that size shares
one compilation of every prediction and fit.

Trend band above the map (``mband``): the similarity trend's speed argument follows its polynomial
exactly for ``MACH_LINEAR`` = 1 line spacing above the top line and saturates within ``MACH_SATURATE`` = 1
more (below the lowest line likewise); the blend weight beta of the default trend reaches 1 one spacing
above the top line. With ``trend="canova"`` the band is the Canova freeze ``(0, MACH_FREEZE)``.

The ``"mlp"`` trend is an option, not the default: where a map has near-vertical choke segments the
network fitted without a line can put that line's choke at the wrong flow. Measurements (leave one speed
line out per map, the MLP trend, the thesis' ±1 % figure) and the rules tried for the line above the map
and not adopted: docs/notes/compressor_mls.md.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import mls_kernel as K
from jturbo.compressor import mls_trend as T
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError, PhysicsPenalty
from jturbo.guards import soft_unit
from jturbo.compressor.scales import Scales, scales_for
from jturbo.maps import CompressorMap
from jturbo.padding import bucket_size, pad_to

NODE_BUCKETS = (64, 128, 256, 512, 1024, 4096)
#: XLA's temporary buffers of the compiled Jacobian of the LOSO radius residual, per pair of padded nodes
#: [bytes] (``memory_analysis()``: 818-896 at 256-4096 nodes, jaxlib 0.10.2 CPU; docs/notes/fit_memory.md)
BYTES_PER_NODE_PAIR = 900
LINE_BUCKETS = (16, 64, 256)
FLOW_CAP = 1.5
#: widths of the speed taper of the correction below / above the mapped speeds, in median line spacings
EFF_TRENDS = ("logistic", "constant", "mlp")
#: efficiency-trend kind of :mod:`mls_trend` per ``eff_trend`` option
EFF_KINDS = {"logistic": "affinity", "constant": "none", "mlp": "mlp"}
#: flow tolerance of the hull test, x the largest mapped flow (points of a line differ slightly in speed)
HULL_TOL = 0.01
R_U_BOUNDS = (1.05, 30.0)  # x median line spacing in N_rel
R_V_BOUNDS = (0.05, 3.0)
R_U_START = 2.0
R_V_START = 0.5
#: speed band of the similarity trend outside the map, in median line spacings: its polynomial followed
#: exactly MACH_LINEAR beyond the boundary lines, then saturating within MACH_SATURATE more (module docstring)
MACH_LINEAR = 1.0
MACH_SATURATE = 1.0
#: widths of the speed taper of the correction below / above the mapped speeds, in median line spacings
TAPER_BELOW = 2.0
TAPER_ABOVE = 2.0
#: virtual grid of the physics refit (speeds, flows per line; :func:`jturbo.compressor.physics.virtual_grid`)
PHYSICS_GRID = (16, 24)
#: the same for the MLP trend: as dense in speed as the MLP family's own penalty grid (between grid speeds
#: a network can still rise or cross; :data:`jturbo.compressor.mlp.MLP_GRID_SPEEDS`)
PHYSICS_GRID_MLP = (80, 24)
#: multistart size of the MLP trend (``trend="mlp"``; the lab's n_starts of the mlp family)
MLP_STARTS = 64


def _bucket(n: int, buckets) -> int:
    return bucket_size(n, buckets, beyond="exact")


def _jnp(tree):
    return jax.tree_util.tree_map(jnp.asarray, tree)


def _np(tree):
    return jax.tree_util.tree_map(lambda a: np.asarray(a, float), tree)


def _pad(a, size: int) -> np.ndarray:
    return pad_to(np.asarray(a, float), size)


# ---- pure model pieces (module level: stable identities for the compile caches) ----------------------
def trend_pr(kind, c, fp, scales, speed, flow):
    """Pi_T at one point with the map's top speed and Mach band (:func:`mls_trend.pressure_ratio`)."""
    return T.pressure_ratio(kind, c, scales, speed, flow, fp["ref"][0], fp["mband"], fp["end"])


def _node_trend_pr(trend, fp, scales):
    return jax.vmap(trend_pr, in_axes=(None, None, None, None, 0, 0))(
        trend, fp["trend"], fp, scales, fp["speed"], fp["flow"])


def _node_trend_eff(trend, fp, ep, scales):
    top = fp["ref"][0]
    return jax.vmap(T.efficiency, in_axes=(None, None, None, 0, 0, None))(trend, ep["trend"], scales,
                                                                          fp["speed"], fp["flow"], top)


def pr_correction(opts, fp, scales, speed, flow, mask=None):
    """(C_Pi, S): the MLS correction of the pressure ratio and the support weight at one point."""
    weight, basis, trend, _ = opts
    e = fp["y"] / _node_trend_pr(trend, fp, scales) - 1.0
    u, v = K.coordinates(fp["ref"], speed, flow)
    v = K.clamp_flow(fp["vbounds"], u, v)
    mk = fp["mask"] if mask is None else mask
    c, S = K.local_value(weight, basis, fp["u"], fp["v"], e, mk, u, v, jnp.exp(fp["log_r"]))
    return K.speed_taper(fp["uband"], u) * K.bound_correction(c, e, mk), S


def eff_correction(opts, fp, ep, scales, speed, flow, mask=None):
    """(C_eta, S): the MLS correction of the efficiency and the support weight at one point."""
    weight, basis, _, eff_kind = opts
    e = ep["y"] - _node_trend_eff(eff_kind, fp, ep, scales)
    u, v = K.coordinates(fp["ref"], speed, flow)
    v = K.clamp_flow(fp["vbounds"], u, v)
    mk = ep["mask"] if mask is None else mask
    c, S = K.local_value(weight, basis, fp["u"], fp["v"], e, mk, u, v, jnp.exp(ep["log_r"]))
    return K.speed_taper(fp["uband"], u) * K.bound_correction(c, e, mk), S


def pressure_ratio(opts, params, scales, speed, flow):
    """Pi = Pi_T (1 + C_Pi) (module docstring) [-]."""
    fp = params["flow"]
    c, _ = pr_correction(opts, fp, scales, speed, flow)
    return trend_pr(opts[2], fp["trend"], fp, scales, speed, flow) * K.positive_factor(c)


def efficiency(opts, params, scales, speed, flow):
    """eta = soft_unit(eta_T + C_eta) in (0, 1) (module docstring) [-]."""
    fp, ep = params["flow"], params["eff"]
    c, _ = eff_correction(opts, fp, ep, scales, speed, flow)
    base = T.efficiency(opts[3], ep["trend"], scales, speed, flow, fp["ref"][0])
    return soft_unit(base + c)


# ---- residuals (cached per option tuple: one compilation per family configuration) -------------------
@functools.lru_cache(maxsize=128)
def trend_pr_residual(opts):
    def residual(c, data):
        pred = jax.vmap(trend_pr, in_axes=(None, None, None, None, 0, 0))(
            opts[2], c, data, data["scales"], data["speed"], data["flow"])
        return pred / data["y"] - 1.0

    return residual


@functools.lru_cache(maxsize=128)
def trend_eff_residual(opts):
    def residual(d, data):
        pred = jax.vmap(T.efficiency, in_axes=(None, None, None, 0, 0, None))(
            opts[3], d, data["scales"], data["speed"], data["flow"], data["ref"][0])
        return pred - data["y"]

    return residual


def _loso_masks(data):
    return data["mask"][None, :] * (data["line"][None, :] != data["line"][:, None])


@functools.lru_cache(maxsize=128)
def loso_pr_residual(opts):
    """LOSO relative error of Pi at every node, the node's own line left out (radii are the unknowns)."""

    def residual(log_r, data):
        fp = dict(data["fp"], log_r=log_r)
        masks = _loso_masks(data)

        def one(s, q, y, mk):
            c, _ = pr_correction(opts, fp, data["scales"], s, q, mk)
            pr = trend_pr(opts[2], fp["trend"], fp, data["scales"], s, q) * K.positive_factor(c)
            return pr / y - 1.0

        return jax.vmap(one)(fp["speed"], fp["flow"], fp["y"], masks)

    return residual


@functools.lru_cache(maxsize=128)
def loso_eff_residual(opts):
    """LOSO efficiency error at every node with efficiency (radii of the efficiency MLS are the unknowns)."""

    def residual(log_r, data):
        fp = data["fp"]
        ep = dict(data["ep"], log_r=log_r)
        masks = data["mask"][None, :] * (data["line"][None, :] != data["line"][:, None])

        def one(s, q, y, mk):
            c, _ = eff_correction(opts, fp, ep, data["scales"], s, q, mk)
            base = T.efficiency(opts[3], ep["trend"], data["scales"], s, q, fp["ref"][0])
            return soft_unit(base + c) - y

        return jax.vmap(one)(fp["speed"], fp["flow"], ep["y"], masks)

    return residual


@functools.lru_cache(maxsize=128)
def physics_pr_residual(opts):
    """[relative trend error on the nodes, physics_weight x penalties of the whole model on the grid]."""
    from jturbo.compressor import physics

    def residual(c, data):
        fp = dict(data["fp"], trend=c)
        scales = data["scales"]
        pred = jax.vmap(trend_pr, in_axes=(None, None, None, None, 0, 0))(
            opts[2], c, fp, scales, fp["speed"], fp["flow"])
        r_data = (pred / fp["y"] - 1.0) * fp["mask"]

        def pr_fn(s, q):
            cc, _ = pr_correction(opts, fp, scales, s, q)
            return trend_pr(opts[2], c, fp, scales, s, q) * K.positive_factor(cc)

        def limit_fn(s):
            return T.head_zero_flow(opts[2], c, scales, s, FLOW_CAP * fp["ref"][1], fp["ref"][0], fp["mband"], fp["end"])

        pen = physics.penalty_residuals(pr_fn, None, data["grid"], limit_fn)
        return jnp.concatenate([r_data, data["physics_weight"] * pen])

    return residual


# ---- the family ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MLS(AbstractCompressorFamily):
    """Moving least squares on the residual of a physical trend (see module docstring).

    Options:
        weight: ``"wendland"`` (C²) or ``"gauss"`` (truncated, C¹) (spec (2.30)).
        basis: ``"linear"`` (m = 3) or ``"quadratic"`` (m = 6) (spec (2.31)).
        trend: pressure-ratio trend ``"canova_similarity"`` (default: Canova (2.40) on and below the map,
            the similarity trend above it), ``"canova"``, ``"similarity"``, ``"affinity"`` (head parabola),
            ``"mlp"`` (the MLP family's Model II network fitted on the same points) or ``"none"`` (plain
            MLS); see :mod:`jturbo.compressor.mls_trend`.
        eff_trend: efficiency trend ``"logistic"`` (logistic of a quadratic in Phi), ``"constant"``
            (logistic of a constant: the mean efficiency) or ``"mlp"`` (the network of ``trend="mlp"``).
        physics_weight: weight of the spec 02 §2.8 penalties in the trend refit (0: plain fit).
        fit_radii: choose the radii by the LOSO error (False: keep the start radii).
        radii: start radii ``(r_u / line spacing, r_v)`` (defaults 2.0 and 0.5).
        max_steps: Levenberg–Marquardt iteration cap per stage (not of the MLP trend's own multistart; the
            default is the Canova family's, whose fit is the Canova trend).
        mlp_starts: multistart size of the MLP trend (``trend="mlp"`` only).
    """

    name = "mls"
    directions = ("II",)
    predicts_efficiency = True
    flags_extrapolation = True
    relative_cost = 4.5
    description = ("moving least squares (spec 2.1) in conformal coordinates (2.35)-(2.36) on the residual "
                   "of a Canova trend (similarity trend above the map); radii by leave-one-speed-line-out error")

    weight: str = "wendland"
    basis: str = "quadratic"
    trend: str = "canova_similarity"
    eff_trend: str = "constant"
    physics_weight: float = 0.0
    fit_radii: bool = True
    radii: tuple = (R_U_START, R_V_START)
    max_steps: int = 300
    mlp_starts: int = MLP_STARTS

    def __post_init__(self):
        K.check_options(self.weight, self.basis)
        if self.trend not in T.TRENDS:
            raise FamilyError(f"mls: unknown trend '{self.trend}' (expected one of {', '.join(T.TRENDS)})")
        if self.eff_trend not in EFF_TRENDS:
            raise FamilyError(f"mls: unknown eff_trend '{self.eff_trend}' (expected one of {', '.join(EFF_TRENDS)})")
        if not (np.isfinite(self.physics_weight) and self.physics_weight >= 0):
            raise FamilyError(f"mls: physics_weight must be >= 0, got {self.physics_weight!r}")
        if self.eff_trend == "mlp" and self.trend != "mlp":
            raise FamilyError(f"mls: eff_trend='mlp' uses the network of trend='mlp', got trend='{self.trend}'")
        if int(self.mlp_starts) < 1:
            raise FamilyError(f"mls: mlp_starts must be >= 1, got {self.mlp_starts!r}")

    @property
    def opts(self) -> tuple:
        """(weight, basis, pressure-ratio trend, efficiency trend kind of :mod:`mls_trend`)."""
        return (self.weight, self.basis, self.trend, EFF_KINDS[self.eff_trend])

    # ---- contract --------------------------------------------------------------------------------------
    def init_params(self, m: CompressorMap, scales: Scales) -> dict:
        return build_params(self, m, scales)

    memory_reason = "the radius fit evaluates the MLS kernel at every pair of map points"

    def fit_memory_bytes(self, n_points: int, n_lines: int) -> float:
        """Estimated peak memory of :meth:`fit` [bytes] (:mod:`jturbo.resources`): the LOSO radius fit
        (>= 3 lines) holds :data:`BYTES_PER_NODE_PAIR` per pair of padded nodes; without it the
        predictions' chunks of ``PREDICT_CHUNK`` queries x nodes dominate."""
        from jturbo.compressor.base import PREDICT_CHUNK

        size = _bucket(int(n_points), NODE_BUCKETS)
        queries = size if (n_lines >= 3 and self.fit_radii) else min(size, PREDICT_CHUNK)
        return float(BYTES_PER_NODE_PAIR) * size * queries

    def pressure_ratio(self, params, scales, speed, mass_flow):
        return pressure_ratio(self.opts, params, scales, speed, mass_flow)

    def efficiency(self, params, scales, speed, mass_flow):
        return efficiency(self.opts, params, scales, speed, mass_flow)

    def flow_limits(self, params, scales, speed):
        fp = params["flow"]
        cap = FLOW_CAP * fp["ref"][1]
        hi = T.head_zero_flow(self.trend, fp["trend"], scales, speed, cap, fp["ref"][0], fp["mband"], fp["end"])
        return jnp.zeros_like(speed), hi

    def extrapolating(self, params, scales, speed, mass_flow):
        """True outside the data hull (module docstring); pure, scalars."""
        hull = params["flow"]["hull"]
        s, lo, hi = hull[:, 0], hull[:, 1], hull[:, 2]
        tol = HULL_TOL * params["flow"]["ref"][1]
        q_lo = jnp.interp(speed, s, lo) - tol
        q_hi = jnp.interp(speed, s, hi) + tol
        return (speed < s[0]) | (speed > s[-1]) | (mass_flow < q_lo) | (mass_flow > q_hi)

    def default_penalty(self) -> PhysicsPenalty:
        """The family's own ``physics_weight`` option."""
        return PhysicsPenalty(self.physics_weight)

    def fit_map(self, m: CompressorMap, direction: str, penalty: PhysicsPenalty, **options) -> CompressorFit:
        """:func:`fit_mls`: ``penalty`` is applied by its penalised refit of the trend, not the generic polish."""
        return fit_mls(self, m, max_steps=int(options.pop("max_steps", self.max_steps)),
                       physics_weight=penalty.weight)

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        """The plain fit (no penalty) of :func:`fit_mls`."""
        return fit_mls(self, m, max_steps=int(options.pop("max_steps", self.max_steps)), physics_weight=0.0)


# ---- set-up and fit (numpy, once per fit) ---------------------------------------------------------------
def line_spacing(m: CompressorMap) -> float:
    s = np.sort(np.asarray(m.line_speeds, float))
    top = float(s[-1])
    return float(np.median(np.diff(s))) / top if s.size > 1 else 0.25


def build_params(family: MLS, m: CompressorMap, scales: Scales) -> dict:
    """Start parameters: nodes, coordinates, hull, trends by linear least squares, start radii."""
    if m.n_points < 3:
        raise FamilyError(f"mls: the map has {m.n_points} points; MLS needs at least 3")
    speed = np.asarray(m.speed, float)
    flow = np.asarray(m.mass_flow, float)
    pr = np.asarray(m.pressure_ratio, float)
    n = speed.size
    size = _bucket(n, NODE_BUCKETS)
    n_top, q_max = float(np.max(m.line_speeds)), float(np.max(flow))
    alpha = np.arctan2(flow / q_max, speed / n_top + K.ARCTAN_EPS)
    a_min, a_max = float(alpha.min()), float(alpha.max())
    if not a_max > a_min:
        a_max = a_min + 1.0
    ref = np.array([n_top, q_max, a_min, a_max])
    u, v = K.coordinates(ref, np.asarray(speed, float), np.asarray(flow, float))
    from jturbo.compressor.physics import line_end_coefficients

    end = np.array(line_end_coefficients(m), float)
    c0 = initial_trend(family.trend, m, scales, end)
    spacing = line_spacing(m)
    log_r = np.log([family.radii[0] * spacing, family.radii[1]])
    order = np.argsort(m.line_speeds)
    hull = []
    for i in order:
        ix = m.line_points(int(i))
        hull.append([float(np.mean(speed[ix])), float(np.min(flow[ix])), float(np.max(flow[ix]))])
    hull = np.array(hull)
    hull[0, 0], hull[-1, 0] = float(speed.min()), float(speed.max())
    n_min = float(np.min(m.line_speeds)) / n_top
    if family.trend == "canova":  # pole of (2.40): no linear continuation of k3 above the map
        mband = np.array([0.0, T.MACH_FREEZE, n_min])
    else:
        mband = np.array([MACH_LINEAR * spacing, MACH_SATURATE * spacing, n_min])
    fp = {"trend": c0, "log_r": log_r, "ref": ref, "mband": mband, "end": end, "vbounds": K.flow_bounds(u, v, np.asarray(m.line)),
          "uband": np.array([float(u.min()), float(u.max()), TAPER_BELOW * line_spacing(m),
                             TAPER_ABOVE * line_spacing(m)]), "speed": _pad(speed, size), "flow": _pad(flow, size),
          "u": _pad(u, size), "v": _pad(v, size), "y": _pad(pr, size),
          "mask": np.concatenate([np.ones(n), np.zeros(size - n)]),
          "hull": _pad(hull, _bucket(hull.shape[0], LINE_BUCKETS))}
    if m.efficiency is not None and np.any(np.asarray(m.efficiency) > 0):
        eta = np.asarray(m.efficiency, float)
        ok = eta > 0
        d0 = (initial_trend("mlp", m, scales) if family.opts[3] == "mlp"
              else T.initial_efficiency(family.opts[3], scales, speed[ok], flow[ok], eta[ok], n_top))
        ep = {"trend": d0, "log_r": log_r.copy(), "y": _pad(np.where(ok, eta, 0.5), size),
              "mask": np.concatenate([ok.astype(float), np.zeros(size - n)])}
    else:
        d0 = initial_trend("mlp", m, scales) if family.opts[3] == "mlp" else np.zeros(T.N_COEF)
        ep = {"trend": d0, "log_r": log_r.copy(), "y": np.full(size, 0.5), "mask": np.zeros(size)}
    return {"flow": fp, "eff": ep}


def initial_trend(kind: str, m: CompressorMap, scales: Scales, end=None):
    """Start coefficients of the pressure-ratio trend (``"canova"``: the Canova fit itself)."""
    if kind == "similarity":
        return T.initial_similarity(m.speed, m.mass_flow, m.pressure_ratio, end, float(np.max(m.line_speeds)),
                                    float(scales.k), m.n_lines)
    if kind == "affinity":
        return T.initial_head(scales, m.speed, m.mass_flow, m.pressure_ratio)
    if kind == "canova":
        from jturbo.compressor import canova

        return canova.Canova().init_params(m, scales)["flow"]
    if kind == "mlp":
        from jturbo.compressor.mlp import CompressorMLP

        return CompressorMLP().init_params(m, scales)["flow"]
    if kind == "canova_similarity":
        return {"canova": initial_trend("canova", m, scales, end),
                "similarity": initial_trend("similarity", m, scales, end)}
    return np.zeros(T.N_COEF)


def radius_bounds(fp: dict, m: CompressorMap):
    """Interval transform and bounds of log (r_u, r_v) (module docstring)."""
    from jturbo.fitting import Interval

    u_lo, v_lo = node_gaps(fp, m)
    lo = np.log([max(R_U_BOUNDS[0] * line_spacing(m), u_lo), max(R_V_BOUNDS[0], v_lo)])
    hi = np.log([max(R_U_BOUNDS[1] * line_spacing(m), 2.0 * u_lo), max(R_V_BOUNDS[1], 2.0 * v_lo)])
    return Interval(jnp.asarray(lo), jnp.asarray(hi)), lo, hi


def node_gaps(fp: dict, m: CompressorMap) -> tuple[float, float]:
    """Smallest admissible radii: 1.05 x the largest gap between neighbouring lines (u) and 1.5 x the
    largest gap between neighbouring points of a line (v), so that every point between two neighbouring
    nodes lies in the support of both (a radius below them would leave holes the LOSO error cannot see
    when the flows of all lines sit at the same angles)."""
    n = m.n_points
    u, v = np.asarray(fp["u"])[:n], np.asarray(fp["v"])[:n]
    line = np.asarray(m.line)
    us = np.sort(np.array([u[line == i].mean() for i in np.unique(line)]))
    u_gap = float(np.max(np.diff(us))) if us.size > 1 else 0.0
    v_gap = max((float(np.max(np.diff(np.sort(v[line == i])))) for i in np.unique(line) if np.sum(line == i) > 1),
                default=0.0)
    return 1.05 * u_gap, 1.5 * v_gap


def _node_lines(m: CompressorMap, size: int) -> np.ndarray:
    line = np.asarray(m.line, float)
    return np.concatenate([line, np.full(size - line.size, -1.0)])


def fit_mlp_trend(family: MLS, m: CompressorMap):
    """(flow parameters, results, notes) of the MLP trend: the plain (unpenalised)
    :class:`~jturbo.compressor.mlp.CompressorMLP` (default network, ``family.mlp_starts`` starts) fitted on
    the same points as the MLS. Its physics penalties, if any, come after the radii, on the whole model
    (:func:`fit_mls` stage 3)."""
    from jturbo.compressor.mlp import CompressorMLP

    fit = CompressorMLP(n_starts=int(family.mlp_starts)).fit(m)
    trend = _np(fit.params["flow"])
    results = {f"trend_{k}": r for k, r in fit.results.items()}
    notes = [f"mls: pressure-ratio trend = MLP Model II ({int(family.mlp_starts)} starts)"]
    return trend, results, notes


def fit_mls(family: MLS, m: CompressorMap, *, max_steps: int = 300, physics_weight: float = 0.0) -> CompressorFit:
    """The MLS fit of the module docstring (trend, LOSO radii, optional physics refit; then efficiency)."""
    from jturbo.fitting import SolverOptions, least_squares

    scales, nominal = scales_for(m)
    params = build_params(family, m, scales)
    fp, ep = params["flow"], params["eff"]
    opts = family.opts
    results, notes = {}, []
    size = fp["mask"].size
    line = _node_lines(m, size)
    can_loso = m.n_lines >= 3 and family.fit_radii
    if not can_loso:
        why = "fit_radii=False" if not family.fit_radii else "fewer than 3 speed lines"
        notes.append(f"mls: radii not fitted ({why}); "
                     f"start radii r_u = {np.exp(fp['log_r'][0]):.3g}, r_v = {np.exp(fp['log_r'][1]):.3g}")
    tr, lo, hi = radius_bounds(fp, m)
    fp["log_r"] = np.clip(fp["log_r"], lo + 1e-9, hi - 1e-9)
    ep["log_r"] = fp["log_r"].copy()

    # 1. pressure-ratio trend
    if family.trend in ("canova", "canova_similarity"):
        from jturbo.compressor import rational_fit as rfit
        from jturbo.compressor.canova import Canova

        cf, _, _ = rfit.fit_flow(m, scales, "II", fit_margin=Canova.fit_margin, mach_extrap=Canova.mach_extrap,
                                 max_steps=max_steps)
        kc = {k: np.asarray(v, float) for k, v in cf.params.items()}
        results["trend"] = cf.result
        if family.trend == "canova":
            fp["trend"] = kc
        else:
            so = (opts[0], opts[1], "similarity", opts[3])
            res = least_squares(trend_pr_residual(so), jnp.asarray(fp["trend"]["similarity"]),
                                {"scales": scales, "speed": fp["speed"], "flow": fp["flow"], "y": fp["y"],
                                 "ref": fp["ref"], "mband": fp["mband"], "end": fp["end"]},
                                weights=fp["mask"], free=T.similarity_free(m.n_lines),
                                options=SolverOptions(max_steps=max_steps))
            fp["trend"] = {"canova": kc, "similarity": np.asarray(res.params)}
            results["trend_above"] = res
    elif family.trend == "mlp":
        fp["trend"], mlp_results, mlp_notes = fit_mlp_trend(family, m)
        if family.opts[3] == "mlp":  # the plain network's efficiency output (before any physics refit)
            ep["trend"] = {k: np.array(v) for k, v in fp["trend"].items()}
        results.update(mlp_results)
        notes.extend(mlp_notes)
    elif family.trend != "none":
        free = T.similarity_free(m.n_lines) if family.trend == "similarity" else None
        res = least_squares(trend_pr_residual(opts), _jnp(fp["trend"]),
                            {"scales": scales, "speed": fp["speed"], "flow": fp["flow"], "y": fp["y"],
                             "ref": fp["ref"], "mband": fp["mband"], "end": fp["end"]},
                            weights=fp["mask"], free=free, options=SolverOptions(max_steps=max_steps))
        fp["trend"] = _np(res.params)
        results["trend"] = res
    # 2. radii by LOSO
    if can_loso:
        data = {"fp": _jnp({k: v for k, v in fp.items() if k != "log_r"}), "scales": scales,
                "line": jnp.asarray(line), "mask": jnp.asarray(fp["mask"])}
        res = least_squares(loso_pr_residual(opts), jnp.asarray(fp["log_r"]), data, weights=fp["mask"],
                            transform=tr, options=SolverOptions(max_steps=max_steps))
        fp["log_r"] = np.asarray(res.params)
        results["radii"] = res
    # 3. physics refit of the trend
    if physics_weight > 0 and family.trend != "none":
        from jturbo.compressor import physics

        n_speeds, n_flow = PHYSICS_GRID_MLP if family.trend == "mlp" else PHYSICS_GRID
        grid = physics.virtual_grid(m, scales, n_speeds=n_speeds, n_flow=n_flow)
        data = {"fp": _jnp(fp), "scales": scales, "grid": grid,
                "physics_weight": jnp.asarray(float(physics_weight))}
        n_pen = int(np.asarray(physics_pr_residual(opts)(_jnp(fp["trend"]), data)).size) - size
        w = np.concatenate([fp["mask"], np.ones(n_pen)])
        free = None
        if family.trend == "mlp":  # the network's data-derived constants (ref, line end) stay fixed
            from jturbo.compressor.mlp import CompressorMLP

            free = CompressorMLP.free_mask(fp["trend"])
        elif family.trend == "similarity":
            free = T.similarity_free(m.n_lines)
        elif family.trend == "canova_similarity":
            # the penalty grid ends at the top mapped speed, where the similarity part has weight 0: it is
            # not identifiable there (freeing it made every such refit end rank-deficient, "not converged")
            free = {"canova": True, "similarity": False}
        # a network's Jacobian is rank-deficient at every optimum (hidden-unit symmetries, saturated units):
        # not a failure (the MLP family fits its networks the same way)
        cov = False if family.trend == "mlp" else "auto"
        res = least_squares(physics_pr_residual(opts), _jnp(fp["trend"]), data, weights=w, free=free,
                            options=SolverOptions(max_steps=max_steps, covariance=cov))
        fp["trend"] = _np(res.params)
        results["physics"] = res
        notes.append(f"mls: pressure-ratio trend refitted with physics penalties (weight {physics_weight:g})")
    elif physics_weight > 0:
        notes.append("mls: trend='none' has no trend to shape; physics_weight ignored")

    # 4. efficiency: trend, then radii by LOSO
    has_eff = bool(np.any(ep["mask"] > 0))
    if has_eff:
        if family.opts[3] != "mlp":  # the MLP trend's network was fitted to the efficiency in stage 1
            data = {"scales": scales, "speed": fp["speed"], "flow": fp["flow"], "y": ep["y"], "ref": fp["ref"]}
            # constant trend: only d_00 (the mean logit) is free
            free = None if family.opts[3] != "none" else np.array([[True, False], [False, False], [False, False]])
            res = least_squares(trend_eff_residual(opts), jnp.asarray(ep["trend"]), data, weights=ep["mask"],
                                free=free, options=SolverOptions(max_steps=max_steps))
            ep["trend"] = np.asarray(res.params)
            results["efficiency_trend"] = res
        if can_loso:
            data = {"fp": _jnp(fp),
                    "ep": _jnp({k: v for k, v in ep.items() if k != "log_r"}), "scales": scales,
                    "line": jnp.asarray(line), "mask": jnp.asarray(ep["mask"])}
            res = least_squares(loso_eff_residual(opts), jnp.asarray(ep["log_r"]), data, weights=ep["mask"],
                                transform=tr, options=SolverOptions(max_steps=max_steps))
            ep["log_r"] = np.asarray(res.params)
            results["efficiency_radii"] = res
    else:
        notes.append("mls: the map has no efficiency data; this fit predicts no efficiency")
    params = {"flow": _np(fp), "eff": _np(ep)}
    fit = CompressorFit(family, params, scales, "II", results, nominal, map_name=m.meta.name,
                        efficiency_fitted=has_eff)
    if nominal:
        fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
    r = np.exp(params["flow"]["log_r"])
    fit.notes.append(f"mls: pressure-ratio radii r_u = {r[0]:.4g} (N_rel), r_v = {r[1]:.4g} (V_rel,trans); "
                     "outside the data the trend alone is used (MLS cannot extrapolate, spec 2.1)")
    fit.notes.extend(notes)
    if not fit.converged:
        stages = [k for k, rr in results.items() if not bool(np.all(rr.converged))]
        fit.notes.append(f"mls: stage(s) did not converge: {', '.join(stages)}")
    return fit


# ---- reporting helpers -------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=128)
def _vm_extrapolating(family):
    return jax.jit(jax.vmap(family.extrapolating, in_axes=(None, None, 0, 0)))


@functools.lru_cache(maxsize=128)
def _vm_diagnostics(family):
    def one(params, scales, s, q):
        fp = params["flow"]
        u, v = K.coordinates(fp["ref"], s, q)
        v = K.clamp_flow(fp["vbounds"], u, v)
        return K.diagnostics(family.weight, family.basis, fp["u"], fp["v"], fp["mask"], u, v, jnp.exp(fp["log_r"]))

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0)))


def extrapolating(fit: CompressorFit, speed, mass_flow) -> np.ndarray:
    """Boolean array: True where ``(speed, mass_flow)`` lies outside the data hull of an MLS fit."""
    fam = fit.family
    if not fam.flags_extrapolation:
        raise FamilyError(f"family '{fam.name}' does not report extrapolation")
    s, q = np.broadcast_arrays(np.asarray(speed, float), np.asarray(mass_flow, float))
    out = _vm_extrapolating(fam)(fit.params, fit.scales, jnp.asarray(s.ravel()), jnp.asarray(q.ravel()))
    return np.asarray(out).reshape(s.shape)


def diagnostics(fit: CompressorFit, speed, mass_flow) -> dict:
    """Local-system diagnostics of the pressure-ratio MLS: ``n_support``, ``min_eig_rel``, ``rank_deficient``,
    ``extrapolating`` (arrays shaped like the broadcast inputs)."""
    fam = fit.family
    s, q = np.broadcast_arrays(np.asarray(speed, float), np.asarray(mass_flow, float))
    n, e, d = _vm_diagnostics(fam)(fit.params, fit.scales, jnp.asarray(s.ravel()), jnp.asarray(q.ravel()))
    return {"n_support": np.asarray(n).reshape(s.shape), "min_eig_rel": np.asarray(e).reshape(s.shape),
            "rank_deficient": np.asarray(d).reshape(s.shape), "extrapolating": extrapolating(fit, s, q)}

"""Moving-least-squares kernel (spec 02 §2.1, thesis (2.30)–(2.36)): weights, bases, conformal coordinates.

Pure JAX, on one query point (vmapped by callers); no I/O, no fitting.

Coordinates (spec (2.35)–(2.36), "conformal mapping"). With ``ref = [N_top, q_max, alpha_min, alpha_max]``::

    N_rel = N / N_top,   V_rel = q / q_max,   alpha = arctan(V_rel / N_rel)                 (2.35)
    V_rel,trans = (alpha - alpha_min) / (alpha_max - alpha_min)                              (2.36)

``q`` is the map's corrected mass flow. At the fixed reference state of the map the corrected volume
flow is the corrected mass flow over the reference density, so the *relative* volume flow of (2.35)
equals the relative corrected mass flow exactly. ``alpha_min``/``alpha_max`` are the extreme angles of
the data. ``arctan(V/N)`` is evaluated as ``arctan2(V_rel, N_rel + 1e-9)``: identical for mapped speeds,
and finite with finite gradients at zero speed (where a flow > 0 maps to alpha = pi/2, and zero flow
at zero speed to alpha = 0).

Weights (spec (2.30): nonzero only inside the domain of influence). With the anisotropic scaled
offset ``d^2 = ((u_i - u)/r_u)^2 + ((v_i - v)/r_v)^2`` (u = N_rel, v = V_rel,trans):

- ``"wendland"`` (Wendland C²): ``w = (1 - d)^4 (4 d + 1)`` for d < 1, else 0. C² everywhere (also at
  d = 0: its derivative in d vanishes there).
- ``"gauss"`` (truncated Gaussian, shifted and tapered so that it is C¹ at the edge):
  ``w = (exp(-d²/c²) - exp(-1/c²)) (1 - d²) / (1 - exp(-1/c²))`` for d < 1, else 0, c = 0.4.
  Value and first derivative vanish at d = 1 (both factors vanish there); C¹, not C².

Bases (spec (2.31)): ``"linear"`` p = [1, du, dv] (m = 3), ``"quadratic"`` p = [1, du, dv, du², du dv, dv²]
(m = 6), in the node offsets scaled by the radii (du = (u_i - u)/r_u, so |p_j| <= 1 inside the
support). A basis centred at the query spans the same polynomials as the spec's p(x), so the local fit
(2.32)–(2.34) is unchanged and ``Y(x) = p(0)^T a(x) = a_0(x)``; centring and scaling only improve the
conditioning of the moment matrix.

Rank deficiency (the rule). The moment matrix A(x) = sum_i w_i p_i p_i^T (2.33) is singular when fewer
than m nodes, or nodes on one line (e.g. one speed line: u_i all equal), lie in the support. The local
system solved is always the Tikhonov-regularised

    (A + diag(lam0, lam0 + lam1 S, ..., lam0 + lam1 S)) a = B y,        S = sum_i w_i

with ``lam0 = 1e-10`` (absolute, weight units) and ``lam1 = 1e-6`` (relative to the support weight S),
and the value returned is ``tau(S) a_0`` with the support taper ``tau(S) = smoothstep5(S / S0)``,
``S0 = 0.25`` (6t⁵ - 15t⁴ + 10t³ on [0, 1], 1 above: exactly 1 wherever the support holds a quarter
of a node's full weight or more). Effects: (i) the regularised matrix is positive definite for every
x, so the solve never fails and is a smooth function of x and of the radii; (ii) where the data
determine the local polynomial (well-spread nodes) the change of (2.32) is of relative order 1e-5;
(iii) directions the nodes do not determine (e.g. the slope across speed when only one speed line is
in the support) get the minimum-norm coefficient (the slope ridge is 1e4 x S/lam0 times larger than
the constant's), i.e. the approximation falls back to the lower-order fit along the determined
directions — constant across speed on a single line; (iv) where the support empties the taper takes
the value smoothly (C²) to 0. The callers approximate a *correction* (residual of a trend), so "0"
means "no data here: the trend alone". :func:`diagnostics` reports the effective node count and the
relative smallest eigenvalue of A/S, and flags a point as rank deficient when fewer than m nodes are
in the support or that eigenvalue is below ``RANK_TOL``.

Evaluation (speed): :func:`local_value` forms A and B y from raw weighted moments of the node coordinates
(a matrix product over the nodes when vmapped over queries) shifted to the query by the binomial
expansion written as two small matrix products (:func:`_shifted_moments`); :func:`local_value_direct` is
the direct form (equal to rounding, tested). Timings of the two forms: docs/notes/compressor_mls.md.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.arrays import array_namespace
from jturbo.guards import smoothstep5, soft_cap, soft_floor

WEIGHTS = ("wendland", "gauss")
BASES = {"linear": 3, "quadratic": 6}
GAUSS_SHAPE = 0.4
LAMBDA_ABS = 1e-10
LAMBDA_REL = 1e-6
SUPPORT_TAPER = 0.25
RANK_TOL = 1e-8
ARCTAN_EPS = 1e-9
CLAMP_MARGIN = 0.05
CLAMP_WIDTH = 0.02


def check_options(weight: str, basis: str) -> None:
    from jturbo.compressor.base import FamilyError

    if weight not in WEIGHTS:
        raise FamilyError(f"mls: unknown weight '{weight}' (expected one of {', '.join(WEIGHTS)})")
    if basis not in BASES:
        raise FamilyError(f"mls: unknown basis '{basis}' (expected one of {', '.join(BASES)})")


# ---- coordinates ------------------------------------------------------------------------------------------
def angle(ref, speed, flow):
    """alpha = arctan(V_rel / N_rel), spec (2.35) [rad] (see module docstring for the zero-speed form)."""
    u = speed / ref[0]
    vrel = flow / ref[1]
    return array_namespace(ref, speed, flow).arctan2(vrel, u + ARCTAN_EPS)


def coordinates(ref, speed, flow):
    """(N_rel, V_rel,trans) of spec (2.35)–(2.36); ``ref = [N_top, q_max, alpha_min, alpha_max]``."""
    u = speed / ref[0]
    v = (angle(ref, speed, flow) - ref[2]) / (ref[3] - ref[2])
    return u, v


def flow_bounds(u, v, line) -> "np.ndarray":
    """``[a_s, b_s, a_c, b_c]``: straight surge/choke boundaries ``v = a + b u`` of the nodes (numpy, once).

    Per speed line the smallest (surge side) and largest (choke side) V_rel,trans; a least-squares line
    through each set in u, shifted outward so that every node lies at least ``CLAMP_MARGIN`` inside.
    """
    import numpy as np

    u, v, line = (np.asarray(a, float) for a in (u, v, line))
    ids = np.unique(line)
    us = np.array([u[line == i].mean() for i in ids])
    lo = np.array([v[line == i].min() for i in ids])
    hi = np.array([v[line == i].max() for i in ids])
    out = []
    for y, sign in ((lo, -1.0), (hi, 1.0)):
        b, a = np.polyfit(us, y, 1) if ids.size >= 2 else (0.0, float(y.mean()))
        shift = sign * (np.max(sign * (v - (a + b * u))) + CLAMP_MARGIN)
        out += [a + shift, b]
    return np.array(out, float)


def _softplus(x):
    return jnp.logaddexp(x, 0.0)


def clamp_flow(bounds, u, v):
    """V_rel,trans held smoothly inside the node boundaries ``[v_s(u), v_c(u)]`` (C∞ two-sided soft clamp).

    ``v -> v_s + w sp((v - v_s)/w)``, then ``-> v_c - w sp((v_c - v)/w)``, w = ``CLAMP_WIDTH``,
    sp = softplus: identity to within ``w exp(-CLAMP_MARGIN / w)`` (2e-3) at every node, constant far
    outside. Effect: beyond the surge or choke side of the data the MLS correction keeps its boundary
    value along each speed line instead of extrapolating its local polynomial, so it adds no slope
    there (the trend's shape rules; spec 02 §2.8 item 2). Across speed (u) it is not clamped: below the
    lowest line the correction fades out with the compact support.
    """
    w = CLAMP_WIDTH
    vs = bounds[0] + bounds[1] * u
    vc = bounds[2] + bounds[3] * u
    v = vs + w * _softplus((v - vs) / w)
    return vc - w * _softplus((vc - v) / w)


def bound_correction(c, e, mask):
    """``c`` held within twice the largest node value magnitude ``E = max |e_i|`` (masked nodes).

    Identity for ``|c| <= E`` (every value the data can justify), smooth (C², soft_cap/soft_floor of width
    E) saturation at ``±2 E`` beyond: the guard against wild values of an ill-conditioned local fit.
    """
    E = jnp.max(jnp.abs(e) * mask) + 1e-12
    return soft_floor(soft_cap(c, 2.0 * E, E), -2.0 * E, E)


def positive_factor(c):
    """``1 + c`` floored smoothly at 0.05 (identity for 1 + c >= 0.1): the factor on the trend stays > 0."""
    return soft_floor(1.0 + c, 0.05, 0.05)


def speed_taper(uband, u):
    """1 on the mapped speed range [u_min, u_max], 0 below u_min - h_lo and above u_max + h_hi (C²).

    ``uband = [u_min, u_max, h_lo, h_hi]`` in N_rel (smoothstep5 across each band). The MLS correction is
    multiplied by it: the data say little about the correction beyond the mapped speeds (MLS cannot
    extrapolate).
    """
    lo = jnp.clip((u - (uband[0] - uband[2])) / uband[2], 0.0, 1.0)
    hi = jnp.clip(((uband[1] + uband[3]) - u) / uband[3], 0.0, 1.0)
    return smoothstep5(lo) * smoothstep5(hi)


# ---- weights and bases ----------------------------------------------------------------------------------
def weight(kind: str, d2):
    """Compact-support weight of the scaled squared distance ``d2`` (module docstring), in [0, 1]."""
    d2 = jnp.maximum(d2, 0.0)
    if kind == "wendland":
        d = jnp.sqrt(jnp.maximum(d2, 1e-30))  # finite gradient at d = 0 (where dw/dd = 0 anyway)
        t = jnp.maximum(1.0 - d, 0.0)
        return t**4 * (4.0 * d + 1.0)
    if kind == "gauss":
        c2 = GAUSS_SHAPE**2
        floor = jnp.exp(-1.0 / c2)
        inside = d2 < 1.0
        dd = jnp.where(inside, d2, 1.0)
        val = (jnp.exp(-dd / c2) - floor) * (1.0 - dd) / (1.0 - floor)
        return jnp.where(inside, val, 0.0)
    raise ValueError(f"unknown weight '{kind}'")


def basis(kind: str, du, dv):
    """Basis p at scaled offsets (du, dv): shape ``du.shape + (m,)`` (spec (2.31))."""
    one = jnp.ones_like(du)
    cols = [one, du, dv]
    if kind == "quadratic":
        cols += [du * du, du * dv, dv * dv]
    return jnp.stack(cols, axis=-1)


def _offsets(nodes_u, nodes_v, u, v, radii):
    return (nodes_u - u) / radii[0], (nodes_v - v) / radii[1]


#: exponents (a, b) of the basis monomials du^a dv^b, in the order of :func:`basis`
EXPONENTS = {"linear": ((0, 0), (1, 0), (0, 1)),
             "quadratic": ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))}


def _powers(x, n):
    out = [jnp.ones_like(x), x]
    for _ in range(2, n + 1):
        out.append(out[-1] * x)
    return out


def moment_system(basis_kind: str, w, du, dv, y):
    """(A, b, S) of (2.32)–(2.33) from the weighted moments ``M_ab = sum_i w_i du_i^a dv_i^b``.

    ``A_jk = M_(e_j + e_k)`` (e_j: exponents of monomial j), ``b_j = sum_i w_i y_i p_j(x_i)``: the same
    numbers as ``P^T W P`` and ``P^T W y`` with 15 (quadratic) or 6 (linear) node sums instead of one
    small matrix product per query (several times faster under ``vmap`` on a CPU).
    """
    ex = EXPONENTS[basis_kind]
    top = 2 * max(a + b for a, b in ex)
    pu, pv = _powers(du, top), _powers(dv, top)
    mom = {}
    for a in range(top + 1):
        for b in range(top + 1 - a):
            mom[(a, b)] = jnp.sum(w * pu[a] * pv[b])
    A = _moment_matrix(ex, mom)
    wy = w * y
    b = jnp.stack([jnp.sum(wy * pu[e[0]] * pv[e[1]]) for e in ex])
    return A, b, mom[(0, 0)]


@functools.lru_cache(maxsize=128)
def _shift_tables(top: int):
    """Constant tables of the binomial shift on the (top + 1) x (top + 1) moment grid: ``(C, E)`` with
    ``C[p, j] = binom(p, j)`` (0 for j > p) and ``E[p, j] = p - j`` (0 for j > p)."""
    from math import comb

    k = np.arange(top + 1)
    C = np.array([[comb(int(p), int(j)) if j <= p else 0 for j in k] for p in k], float)
    E = np.maximum(k[:, None] - k[None, :], 0)
    return C, E


def _shift_matrix(a, top: int):
    """``S[p, j] = binom(p, j) (-a)^(p - j)`` (lower triangular): moments about 0 -> moments about a."""
    C, E = _shift_tables(top)
    return C * jnp.stack(_powers(-a, top))[E]


def _shifted_moments(raw, a, b, top: int):
    """Central moments ``M[p, q] = sum_i w_i (a_i - a)^p (b_i - b)^q`` from the raw grid
    ``raw[j, l] = sum_i w_i a_i^j b_i^l`` (both (top + 1) x (top + 1); entries with p + q > top are not
    used): the binomial expansion in each coordinate, ``M = S(a) raw S(b)^T``. Two small matrix products
    instead of the expansion written out term by term (a few hundred operations to trace, lower and
    compile per use)."""
    return _shift_matrix(a, top) @ raw @ _shift_matrix(b, top).T


@functools.lru_cache(maxsize=128)
def _raw_keys(top: int):
    """Monomials ``(j, l)``, j + l <= top, of the raw moments, and their places on the (top + 1)^2 grid
    (index into the moment vector with a 0 appended: grid entries with j + l > top read that 0)."""
    keys = [(j, l) for j in range(top + 1) for l in range(top + 1 - j)]
    grid = np.full((top + 1, top + 1), len(keys))
    for k, (j, l) in enumerate(keys):
        grid[j, l] = k
    return keys, grid


def _on_grid(raw, grid):
    return jnp.concatenate([raw, jnp.zeros(1, raw.dtype)])[grid]


@functools.lru_cache(maxsize=128)
def _moment_index(basis_kind: str, top: int):
    """Flat indices into the (top + 1)^2 moment grid of ``A_jk = M_(e_j + e_k)`` and of ``b_j = My_(e_j)``."""
    ex = EXPONENTS[basis_kind]
    iA = np.array([[(ej[0] + ek[0]) * (top + 1) + ej[1] + ek[1] for ek in ex] for ej in ex])
    top_b = top // 2
    ib = np.array([e[0] * (top_b + 1) + e[1] for e in ex])
    return iA, ib


def local_value(weight_kind: str, basis_kind: str, nodes_u, nodes_v, y, mask, u, v, radii):
    """MLS value ``Y(x) = tau(S) p(0)^T A^-1 B y`` (2.32)–(2.34) with the regularisation rule; (Y, S).

    ``nodes_u, nodes_v, y, mask``: node coordinates, values and 0/1 mask (padding and held-out nodes 0);
    ``(u, v)``: the query; ``radii = (r_u, r_v)``.

    Evaluation: the entries of A and B y are moments of the weights in the query-centred scaled offsets;
    they are computed as *raw* moments ``sum_i w_i a_i^j b_i^l`` of the node coordinates (one weighted sum
    per monomial: a matrix product when vmapped over queries, the node monomials do not depend on the
    query) and shifted to the query by the binomial expansion (:func:`_shifted_moments`). The coordinates
    are centred at the node centroid and scaled by the radii, so inside the support the raw monomials stay
    of order (data extent / radius)^4 and the shift loses no more than that factor of float64 rounding
    (relative 1e-12 for extents of 30 radii; :func:`moment_system` is the direct form, equal to rounding).
    """
    ex = EXPONENTS[basis_kind]
    top_b = max(p + q for p, q in ex)
    top = 2 * top_b
    n_mask = jnp.maximum(jnp.sum(mask), 1.0)
    cu, cv = jnp.sum(nodes_u * mask) / n_mask, jnp.sum(nodes_v * mask) / n_mask
    ai, bi = (nodes_u - cu) / radii[0], (nodes_v - cv) / radii[1]
    a, b = (u - cu) / radii[0], (v - cv) / radii[1]
    du, dv = ai - a, bi - b
    w = weight(weight_kind, du * du + dv * dv) * mask
    pa, pb = _powers(ai, top), _powers(bi, top)
    keys, grid = _raw_keys(top)
    keys_y, grid_y = _raw_keys(top_b)
    G = jnp.stack([pa[j] * pb[l] for j, l in keys], axis=-1)            # (N, K): query independent
    Gy = jnp.stack([y * pa[j] * pb[l] for j, l in keys_y], axis=-1)      # (N, K_y)
    mom = _shifted_moments(_on_grid(w @ G, grid), a, b, top)
    mom_y = _shifted_moments(_on_grid(w @ Gy, grid_y), a, b, top_b)
    iA, ib = _moment_index(basis_kind, top)
    return _regularised_value(mom.reshape(-1)[iA], mom_y.reshape(-1)[ib], mom[0, 0])


def local_value_direct(weight_kind: str, basis_kind: str, nodes_u, nodes_v, y, mask, u, v, radii):
    """:func:`local_value` with A and B y formed directly (:func:`moment_system`): the reference form."""
    du, dv = _offsets(nodes_u, nodes_v, u, v, radii)
    w = weight(weight_kind, du * du + dv * dv) * mask
    A, b, S = moment_system(basis_kind, w, du, dv, y)
    return _regularised_value(A, b, S)


def _moment_matrix(ex, mom):
    """A_jk = M_(e_j + e_k) for the basis exponents ``ex`` (2.32)."""
    return jnp.stack([jnp.stack([mom[(ej[0] + ek[0], ej[1] + ek[1])] for ek in ex]) for ej in ex])


def _regularised_value(A, rhs, S):
    """(tau(S) a_0, S) with a = (A + ridge)^-1 rhs: the regularisation rule of the module docstring."""
    ridge = LAMBDA_ABS + LAMBDA_REL * S * (jnp.arange(A.shape[-1]) > 0)
    coef = jnp.linalg.solve(A + jnp.diag(ridge), rhs)
    return taper(S) * coef[0], S


def taper(S):
    """Support taper tau(S) = smoothstep5(S / SUPPORT_TAPER) (module docstring), C², in [0, 1]."""
    return smoothstep5(S / SUPPORT_TAPER)


def diagnostics(weight_kind: str, basis_kind: str, nodes_u, nodes_v, mask, u, v, radii):
    """``(n_support, min_eig_rel, rank_deficient)`` of the local moment matrix at (u, v) (not for gradients).

    ``n_support``: nodes with nonzero weight; ``min_eig_rel``: smallest eigenvalue of A(x)/S(x) (0 when
    S = 0); rank deficient when ``n_support < m`` or ``min_eig_rel < RANK_TOL``.
    """
    du, dv = _offsets(nodes_u, nodes_v, u, v, radii)
    w = weight(weight_kind, du * du + dv * dv) * mask
    P = basis(basis_kind, du, dv)
    A = (P * w[:, None]).T @ P
    S = jnp.sum(w)
    ev = jnp.linalg.eigvalsh(A / jnp.where(S > 0, S, 1.0))
    min_eig = jax.lax.stop_gradient(jnp.where(S > 0, ev[0], 0.0))
    n_support = jnp.sum(w > 0)
    deficient = (n_support < P.shape[-1]) | (min_eig < RANK_TOL)
    return n_support, min_eig, deficient

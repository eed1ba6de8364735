"""Model II pressure ratio with an analytic forward derivative, for the physics polish of the MLP.

The penalised residual of :mod:`jturbo.compressor.mlp` evaluates the network's pressure ratio at ~4000
virtual points; ``jacfwd`` through the network there costs half of a polish step. :func:`pressure_ratio`
is the same function (:func:`jturbo.compressor.mlp.pr_and_eff`, spec (M39) with the head normalisation of
the module docstring) with a custom JVP in the network coefficients (W1, b1, W2, b2)::

    dPi = dPi/db * c * dy_0,   b = 1 + c y_0,  c = h_ref (N / N_ref)^2
    dy_0 = sum_ij dW1[i, j] u_i W2[j, 0] D_j + sum_j db1[j] W2[j, 0] D_j + sum_j dW2[j, 0] h_j + db2[0]

(``D = f'(a)``, ``dPi/db`` by forward differentiation of the scalar head map). The data-derived constants
``ref`` and ``line_end`` and the point (N, m) are treated as constants: their tangents are NOT propagated
(they are held fixed in every MLP fit: :meth:`jturbo.compressor.mlp.CompressorMLP.free_mask`). Use it only
for fits with that mask; anything else should differentiate :func:`jturbo.compressor.mlp.pr_and_eff`.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from jturbo.compressor.mlp_lm import activation_and_slope
from jturbo.compressor.mlp_network import GAMMA, _positive, pr_and_eff


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _pr(activation, net, ref, line_end, speed, mass_flow):
    return pr_and_eff(dict(net, ref=ref, line_end=line_end), speed, mass_flow, activation)[0]


@_pr.defjvp
def _pr_jvp(activation, primals, tangents):
    net, ref, line_end, s, q = primals
    dnet = tangents[0]
    e = (GAMMA - 1.0) / GAMMA
    u = jnp.stack([2.0 * s / ref[0] - 1.0, 2.0 * q / (line_end[0] + line_end[1] * s) - 1.0])
    h, D = activation_and_slope(u @ net["W1"] + net["b1"], activation)
    y0 = h @ net["W2"][:, 0] + net["b2"][0]
    c = (ref[2] ** e - 1.0) * (s / ref[0]) ** 2
    pr, dpr = jax.jvp(lambda b: _positive(b) ** (1.0 / e), (1.0 + c * y0,), (jnp.ones_like(y0),))
    wd = net["W2"][:, 0] * D
    dy = (jnp.sum(dnet["W1"] * (u[:, None] * wd[None, :])) + jnp.dot(dnet["b1"], wd)
          + jnp.dot(dnet["W2"][:, 0], h) + dnet["b2"][0])
    return pr, dpr * c * dy


def pressure_ratio(flow: dict, speed, mass_flow, activation: str):
    """Pi of the Model II network at one point (value of ``pr_and_eff``; analytic JVP, module docstring)."""
    net = {k: flow[k] for k in ("W1", "W2", "b1", "b2")}
    return _pr(activation, net, flow["ref"], flow["line_end"], speed, mass_flow)

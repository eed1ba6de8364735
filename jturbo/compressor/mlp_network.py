"""The MLP families' network and output maps (spec (M38)-(M39)), shared by :mod:`jturbo.compressor.mlp`
and its solvers (:mod:`jturbo.compressor.mlp_polish`, :mod:`jturbo.compressor.mlp_search`).

One hidden layer, ``y = act(u W1 + b1) W2 + b2`` with inputs ``u`` scaled to [-1, 1] (speed by the reference
speed, flow by the affine line end ``c0 + c1 N``). Model II: ``Pi = P(1 + h)^(gamma / (gamma - 1))`` with
``h = (Pi_ref^((gamma-1)/gamma) - 1) (N / N_ref)^2 y_0`` and ``P`` the C¹ floor :func:`_positive` at
``HEAD_FLOOR``; efficiency ``eta = EFF_FLOOR + (1 - 2 EFF_FLOOR) soft_unit(y_1)``, in (0, 1) for every y
(the full statement: the module docstring of :mod:`jturbo.compressor.mlp`). :func:`_padded` pads a map's
points to :data:`MLP_BUCKETS` sizes with zero-weight copies of the last point.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.guards import soft_unit
from jturbo.maps import CompressorMap
from jturbo.padding import bucket_size, pad_to, point_mask

#: point-count buckets of the padded data (masked by zero weights)
MLP_BUCKETS = (64, 128, 256, 512, 1024, 4096, 16384, 65536)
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


def _padded(m: CompressorMap, efficiency_weight: float = 1.0) -> dict:
    n = m.n_points
    size = bucket_size(n, MLP_BUCKETS)
    mask = point_mask(n, size)

    def pad(a):
        return pad_to(np.asarray(a, float), size)

    eff = np.asarray(m.efficiency, float) if m.efficiency is not None else np.zeros(n)
    w_eff = (eff > 0).astype(float) if m.efficiency is not None else np.zeros(n)
    return {"speed": pad(m.speed), "mass_flow": pad(m.mass_flow), "pressure_ratio": pad(m.pressure_ratio),
            "efficiency": pad(eff), "w": mask, "w_eff": float(efficiency_weight) * pad(w_eff) * mask}

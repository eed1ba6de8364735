"""The constrained problem on pytrees and its scaling.

    min f(u, p)   s.t.   g(u, p) <= 0,   h(u, p) = 0,   lower <= u <= upper

``u`` is any pytree of float arrays (the controls), ``p`` any pytree of per-instance parameters
(vmapped in a batch), ``g`` and ``h`` return 1-D arrays (or are None: no such constraints).

Scaling (all optional, default 1): the solver works on x = u / control_scale (componentwise), on
f / objective_scale, g_i / inequality_scale_i and h_j / equality_scale_j. Tolerances, KKT residuals
and the active-set test are in these scaled units, so scales should be "a typical change that
matters" (e.g. 1 % of a reference value). Multipliers are reported in physical units:
lambda_i = lambda_scaled_i * objective_scale / inequality_scale_i (d f / d g_i at the optimum), the
same for equalities; bound multipliers z = z_scaled * objective_scale / control_scale.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

import jax.numpy as jnp


@dataclass(frozen=True, eq=False)
class Problem:
    """A smooth constrained problem; see the module docstring. Hashable by identity (compile cache key).

    ``lower``/``upper``/``control_scale``: pytrees with the structure of ``u`` or scalars (broadcast);
    None means unbounded (-inf / +inf) or scale 1. ``inequality_scale``/``equality_scale``: scalars or
    1-D arrays with one entry per constraint row.
    """

    objective: Callable[[Any, Any], Any]
    inequality: Optional[Callable[[Any, Any], Any]] = None
    equality: Optional[Callable[[Any, Any], Any]] = None
    lower: Any = None
    upper: Any = None
    control_scale: Any = None
    objective_scale: float = 1.0
    inequality_scale: Any = None
    equality_scale: Any = None

    def inequality_values(self, u, p):
        """g(u, p) as a 1-D array (length 0 when the problem has none)."""
        if self.inequality is None:
            return jnp.zeros((0,), dtype=jnp.result_type(float))
        return jnp.atleast_1d(jnp.asarray(self.inequality(u, p)))

    def equality_values(self, u, p):
        """h(u, p) as a 1-D array (length 0 when the problem has none)."""
        if self.equality is None:
            return jnp.zeros((0,), dtype=jnp.result_type(float))
        return jnp.atleast_1d(jnp.asarray(self.equality(u, p)))

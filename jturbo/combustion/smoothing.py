"""Savitzky-Golay smoothing and differentiation of uniformly sampled traces (pure JAX kernels).

Heat-release analysis differentiates a noisy pressure; differentiating raw samples amplifies the noise
(spec 04 §4.2: "smoothing before differentiation"). The filter used here is the Savitzky-Golay filter
(Savitzky & Golay, Anal. Chem. 36 (1964) 1627): at every sample, a polynomial of degree ``order`` is
fitted by least squares to the ``window`` samples centred on it, and its value (``deriv=0``) or its
``deriv``-th derivative at the centre is returned. This is a linear, zero-phase FIR filter: the
coefficients are one row of the pseudo-inverse of the Vandermonde matrix,

    c = (pinv(A))[deriv] * deriv! / delta^deriv,   A[i, j] = (i - h)^j,  i = 0..window-1,  h = window // 2,

applied as a correlation. It preserves polynomials up to degree ``order`` exactly (so a smooth pressure
curve is not biased the way a moving average flattens the pressure peak) and, for a given noise
reduction, keeps the peak shape better than a low-pass filter of the same width.

Edges: the first and last ``h`` samples use the polynomial fitted to the first / last ``window`` samples,
evaluated at their own positions (scipy's ``mode="interp"``), so no sample is padded or extrapolated.

Choice of width: ``window`` of about 2-5 deg of crank angle at the sample spacing of typical indicating
data (0.1-1 deg), ``order`` 2-4. The -3 dB cut-off of an order-``o``, width-``w`` filter is roughly
``(o + 1) / (3.2 w - 4.6)`` cycles per sample (Schafer, IEEE SP Mag. 2011).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.errors import JturboError


def _check(window: int, order: int, deriv: int, n: int | None = None) -> None:
    if window < 3 or window % 2 == 0:
        raise JturboError(f"Savitzky-Golay window must be an odd integer >= 3, got {window}")
    if not 0 <= order < window:
        raise JturboError(f"Savitzky-Golay order must satisfy 0 <= order < window, got order={order}, window={window}")
    if not 0 <= deriv <= order:
        raise JturboError(f"Savitzky-Golay deriv must satisfy 0 <= deriv <= order, got deriv={deriv}, order={order}")
    if n is not None and n < window:
        raise JturboError(f"signal of {n} samples is shorter than the Savitzky-Golay window {window}")


def savgol_coefficients(window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Filter taps (length ``window``) such that ``y_s[k] = sum_i c[i] * y[k - h + i]`` (module docstring)."""
    _check(window, order, deriv)
    h = window // 2
    x = np.arange(window, dtype=np.float64) - h
    A = x[:, None] ** np.arange(order + 1)[None, :]
    return np.linalg.pinv(A)[deriv] * math.factorial(deriv) / delta**deriv


def _edge_matrix(window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    """(h, window) matrix giving the smoothed values of the first h samples from the first window samples."""
    h = window // 2
    x = np.arange(window, dtype=np.float64)
    A = x[:, None] ** np.arange(order + 1)[None, :]
    coef = np.linalg.pinv(A)  # (order+1, window): polynomial coefficients from samples
    # derivative of sum_j c_j x^j, evaluated at x = 0..h-1
    rows = []
    for k in range(h):
        d = np.zeros(order + 1)
        for j in range(deriv, order + 1):
            d[j] = math.factorial(j) / math.factorial(j - deriv) * float(k) ** (j - deriv)
        rows.append(d @ coef)
    return np.asarray(rows) / delta**deriv


def savgol_filter(y, window: int, order: int, deriv: int = 0, delta: float = 1.0):
    """Savitzky-Golay smoothed signal (``deriv=0``) or derivative along the last axis.

    Args:
        y: samples on a uniform grid (1-D, or batched with the samples on the last axis); a JAX array
            gives a JAX result (jit/grad-safe), anything else a numpy result.
        window: odd number of samples per local fit; order: polynomial degree; deriv: derivative order;
        delta: sample spacing (derivatives are per unit of ``delta``).
    """
    return _savgol(jnp if isinstance(y, jax.Array) else np, y, window, order, deriv, delta)


def _savgol(xp, y, window: int, order: int, deriv: int = 0, delta: float = 1.0):
    y = xp.asarray(y, dtype=xp.float64)
    n = y.shape[-1]
    _check(window, order, deriv, n)
    h = window // 2
    c = xp.asarray(savgol_coefficients(window, order, deriv, delta))
    # interior by correlation: windows (n - 2h, window) as a strided gather
    idx = np.arange(n - 2 * h)[:, None] + np.arange(window)[None, :]
    interior = y[..., idx] @ c
    E = xp.asarray(_edge_matrix(window, order, deriv, delta))
    left = y[..., :window] @ E.T
    # right edge: mirror the problem (x -> -x flips odd derivatives)
    right = (y[..., ::-1][..., :window] @ E.T)[..., ::-1] * (-1.0) ** deriv
    return xp.concatenate([left, interior, right], axis=-1)

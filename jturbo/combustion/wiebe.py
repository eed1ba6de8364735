"""Single and double Wiebe burn laws (spec 04 §4.1, thesis (3.1)), pure JAX.

Single Wiebe, with y = (theta - theta_s)/dtheta_b::

    x(theta)     = 1 - exp(-a y^n)                      (y >= 0; 0 before)          spec (3.1)
    dx/dtheta    = a n / dtheta_b * y^(n-1) * exp(-a y^n)                            [1/deg]

theta_s = start of combustion [deg], dtheta_b = duration [deg], n = form exponent (many texts write
m + 1), a = efficiency parameter (a = ln 1000 = 6.908 gives x = 0.999 at theta_s + dtheta_b).

Note: a and dtheta_b are not separately identifiable (a y^n = ((theta - theta_s)/(dtheta_b a^(-1/n)))^n);
fits therefore hold a fixed (6.908) unless asked otherwise.

Double Wiebe (premixed + diffusion), weights beta and 1 - beta::

    x = beta x_p(theta; theta_s, dtheta_p, n_p) + (1 - beta) x_d(theta; theta_s + delay, dtheta_p + extra, n_d)

Ordering constraint (so that the two stages cannot swap during a fit): the diffusion stage starts
``delay >= 0`` after the premixed one and lasts ``extra >= 0`` longer (``dtheta_d = dtheta_p + extra``);
fits put Positive transforms on ``delay`` and ``extra`` and an Interval(0, 1) on ``beta``.

Smooth onset (finite gradients at the start of combustion). The sharp law has y^n with a kink (n > 1)
or an infinite slope (n < 1) at y = 0, and ``where(y > 0, y**n, 0)`` has NaN gradients for y < 0. Here y
is replaced by the softplus ramp

    y_s = w * softplus(y / w) = w * ln(1 + exp(y/w)),      w = ``ONSET_WIDTH`` (fraction of the duration)

which equals max(y, 0) up to w ln 2 at y = 0 and converges to it exponentially on both sides; y_s^n is
computed as exp(n ln y_s) with ln y_s evaluated stably (ln softplus(u) -> u for u -> -inf), so values
and all derivatives are finite everywhere. The burn rate is the exact theta-derivative of the smoothed
x (so its integral is exactly the smoothed x), evaluated as exp((n-1) ln y_s + ln sigmoid(y/w) - a y_s^n)
so that y_s^(n-1) cannot overflow for n < 1 far before the onset. Error against the sharp law:
x(theta_s) = 1 - exp(-a (w ln 2)^n) (4.8e-3 for n = 1, 1.3e-4 for n = 1.5, 4.2e-2 for n = 0.7 at
w = 1e-3), decaying within a few w on both sides.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.errors import JturboError

#: a = ln(1000): 99.9 % burned at theta_s + duration
A_DEFAULT = float(np.log(1000.0))
#: width of the smooth onset, as a fraction of the burn duration
ONSET_WIDTH = 1e-3
_U_MIN = -30.0


#: unit and meaning of every Wiebe parameter as :func:`jturbo.combustion.fit.wiebe_to_dict` names it
#: (angles in crank-angle degrees after TDC; ``theta_s_d``/``duration_d`` are derived for a double Wiebe)
PARAM_UNITS: dict[str, tuple[str, str]] = {
    "theta_s": ("deg ATDC", "start of combustion (double: of the premixed stage)"),
    "duration": ("deg", "burn duration (x = 0.999 at theta_s + duration for a = ln 1000)"),
    "n": ("-", "form exponent"),
    "a": ("-", "efficiency parameter (held at ln 1000 = 6.908 unless fitted)"),
    "delay": ("deg", "diffusion-stage start after the premixed start"),
    "duration_p": ("deg", "premixed-stage duration"),
    "extra": ("deg", "diffusion-stage duration minus premixed-stage duration"),
    "n_p": ("-", "premixed-stage form exponent"),
    "n_d": ("-", "diffusion-stage form exponent"),
    "beta": ("-", "premixed fraction of the fuel energy (0...1)"),
    "theta_s_d": ("deg ATDC", "diffusion-stage start (theta_s + delay)"),
    "duration_d": ("deg", "diffusion-stage duration (duration_p + extra)"),
}


def param_unit(name: str) -> str:
    """Unit of a Wiebe parameter (:data:`PARAM_UNITS`); raises for an unknown name."""
    if name not in PARAM_UNITS:
        raise JturboError(f"unknown Wiebe parameter '{name}' (known: {', '.join(PARAM_UNITS)})")
    return PARAM_UNITS[name][0]


class SingleWiebe(NamedTuple):
    """Single Wiebe parameters: start theta_s [deg], duration [deg], form exponent n, efficiency a."""

    theta_s: float
    duration: float
    n: float
    a: float = A_DEFAULT


class DoubleWiebe(NamedTuple):
    """Double Wiebe (premixed + diffusion) with the ordering constraint of the module docstring.

    theta_s [deg] premixed start; delay [deg] >= 0 diffusion start after it; duration_p [deg];
    extra [deg] >= 0 (duration_d = duration_p + extra); n_p, n_d form exponents; beta premixed fraction.
    """

    theta_s: float
    delay: float
    duration_p: float
    extra: float
    n_p: float
    n_d: float
    beta: float
    a: float = A_DEFAULT

    @property
    def theta_s_d(self):
        return self.theta_s + self.delay

    @property
    def duration_d(self):
        return self.duration_p + self.extra

    @classmethod
    def from_stages(cls, theta_s_p, duration_p, n_p, theta_s_d, duration_d, n_d, beta, a=A_DEFAULT) -> DoubleWiebe:
        """From the two stages' own starts and durations (must satisfy the ordering constraint)."""
        if not (theta_s_d >= theta_s_p and duration_d >= duration_p):
            raise JturboError("double Wiebe ordering: the diffusion stage must start no earlier and last no "
                              f"shorter than the premixed one (got starts {theta_s_p}, {theta_s_d}; durations "
                              f"{duration_p}, {duration_d})")
        return cls(theta_s_p, theta_s_d - theta_s_p, duration_p, duration_d - duration_p, n_p, n_d, beta, a)


def _log_ramp(y, w):
    """ln(w softplus(y/w)), stable and with finite gradients for all y."""
    u = y / w
    u_safe = jnp.where(u < _U_MIN, _U_MIN, u)
    return jnp.log(w) + jnp.where(u < _U_MIN, u, jnp.log(jax.nn.softplus(u_safe)))


def wiebe_fraction(theta, theta_s, duration, n, a=A_DEFAULT, onset=ONSET_WIDTH):
    """Burned fraction x(theta) of one Wiebe stage, spec (3.1), with the smooth onset (module docstring)."""
    y = (jnp.asarray(theta) - theta_s) / duration
    return -jnp.expm1(-a * jnp.exp(n * _log_ramp(y, onset)))


def wiebe_rate(theta, theta_s, duration, n, a=A_DEFAULT, onset=ONSET_WIDTH):
    """dx/dtheta [1/deg] of one Wiebe stage: the exact derivative of :func:`wiebe_fraction`."""
    y = (jnp.asarray(theta) - theta_s) / duration
    ly = _log_ramp(y, onset)
    yn = jnp.exp(n * ly)
    # y_s^(n-1) * sigmoid(y/w) combined in the log domain: for n < 1 far before the onset y_s^(n-1) alone overflows
    return a * n / duration * jnp.exp((n - 1.0) * ly + jax.nn.log_sigmoid(y / onset) - a * yn)


def burned_fraction(params, theta, onset=ONSET_WIDTH):
    """x(theta) for a :class:`SingleWiebe` or :class:`DoubleWiebe`."""
    if isinstance(params, DoubleWiebe):
        xp = wiebe_fraction(theta, params.theta_s, params.duration_p, params.n_p, params.a, onset)
        xd = wiebe_fraction(theta, params.theta_s + params.delay, params.duration_p + params.extra, params.n_d,
                            params.a, onset)
        return params.beta * xp + (1.0 - params.beta) * xd
    if isinstance(params, SingleWiebe):
        return wiebe_fraction(theta, params.theta_s, params.duration, params.n, params.a, onset)
    raise JturboError(f"not a Wiebe parameter set: {type(params).__name__}")


def burn_rate(params, theta, onset=ONSET_WIDTH):
    """dx/dtheta [1/deg] for a :class:`SingleWiebe` or :class:`DoubleWiebe`."""
    if isinstance(params, DoubleWiebe):
        rp = wiebe_rate(theta, params.theta_s, params.duration_p, params.n_p, params.a, onset)
        rd = wiebe_rate(theta, params.theta_s + params.delay, params.duration_p + params.extra, params.n_d,
                        params.a, onset)
        return params.beta * rp + (1.0 - params.beta) * rd
    if isinstance(params, SingleWiebe):
        return wiebe_rate(theta, params.theta_s, params.duration, params.n, params.a, onset)
    raise JturboError(f"not a Wiebe parameter set: {type(params).__name__}")


def stage_fractions(params: DoubleWiebe, theta, onset=ONSET_WIDTH):
    """(beta x_p, (1 - beta) x_d): the two stages' contributions to the double Wiebe burned fraction."""
    xp = wiebe_fraction(theta, params.theta_s, params.duration_p, params.n_p, params.a, onset)
    xd = wiebe_fraction(theta, params.theta_s_d, params.duration_d, params.n_d, params.a, onset)
    return params.beta * xp, (1.0 - params.beta) * xd


def burn_angle(params, fraction, a=None):
    """Crank angle [deg] where a *single* Wiebe reaches ``fraction`` (sharp law): theta_s + dtheta (-ln(1-f)/a)^(1/n)."""
    if not isinstance(params, SingleWiebe):
        raise JturboError("burn_angle is closed-form for SingleWiebe only")
    aa = params.a if a is None else a
    return params.theta_s + params.duration * (-jnp.log1p(-fraction) / aa) ** (1.0 / params.n)


def single_from_burn_angles(ca10: float, ca50: float, ca90: float, a: float = A_DEFAULT) -> SingleWiebe:
    """The single Wiebe through CA10, CA50 and CA90 exactly (deterministic start for fits).

    With c_f = -ln(1 - f)/a, CA_f = theta_s + dtheta c_f^(1/n). The ratio (CA90 - CA50)/(CA50 - CA10)
    depends on n only (decreasing in n); it is solved by bisection on n in [0.3, 20], then dtheta and theta_s
    follow linearly.
    """
    if not ca10 < ca50 < ca90:
        raise JturboError(f"burn angles must increase: CA10={ca10}, CA50={ca50}, CA90={ca90}")
    c = {f: -np.log1p(-f) / a for f in (0.1, 0.5, 0.9)}
    target = (ca90 - ca50) / (ca50 - ca10)

    def ratio(n):
        r = {f: c[f] ** (1.0 / n) for f in c}
        return (r[0.9] - r[0.5]) / (r[0.5] - r[0.1])

    lo, hi = 0.3, 20.0
    target = float(np.clip(target, ratio(hi) * (1 + 1e-9), ratio(lo) * (1 - 1e-9)))
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if ratio(mid) > target:
            lo = mid
        else:
            hi = mid
    n = 0.5 * (lo + hi)
    dur = (ca90 - ca10) / (c[0.9] ** (1 / n) - c[0.1] ** (1 / n))
    ths = ca10 - dur * c[0.1] ** (1 / n)
    return SingleWiebe(float(ths), float(dur), float(n), float(a))

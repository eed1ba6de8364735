"""Slider-crank kinematics of one cylinder (spec 04 §4.2), pure JAX.

    V(theta)    = V_c + (pi B^2/4) (l + a_c - a_c cos(theta) - sqrt(l^2 - a_c^2 sin^2(theta)))
    dV/dtheta   = (pi B^2/4) a_c sin(theta) (1 + a_c cos(theta) / sqrt(l^2 - a_c^2 sin^2(theta)))
    A_wall      = 2 (pi B^2/4) + pi B (x(theta) + V_c / (pi B^2/4))       (head + piston + liner)

theta is the crank angle from firing TDC, a_c = S/2 the crank radius, l the connecting-rod length,
V_c = V_d/(CR - 1). Angles are taken in **degrees** (``*_deg`` functions) and derivatives are per degree;
volumes in m^3, areas in m^2. All functions are elementwise in theta and accept a geometry whose leaves
are floats or arrays (vmapped geometries); the compression ratio can be passed separately so that it can
be a fitted parameter.

The functions are array-namespace generic: with any JAX array (or tracer) among the inputs they are
pure JAX (jit/vmap/grad-safe); with plain numbers and numpy arrays they evaluate in numpy, so that
analysis code outside a fit does not trigger a JAX compilation per array shape.
"""

from __future__ import annotations

import numpy as np

from jturbo.arrays import array_namespace
from jturbo.traces import EngineGeometry

DEG = np.pi / 180.0


def piston_position(theta_deg, geom: EngineGeometry):
    """Piston displacement from TDC x(theta) = l + a_c - a_c cos(theta) - sqrt(l^2 - a_c^2 sin^2(theta)) [m]."""
    xp = array_namespace(theta_deg, geom)
    th = xp.asarray(theta_deg) * DEG
    a, l = geom.stroke_m / 2.0, geom.conrod_m
    return l + a - a * xp.cos(th) - xp.sqrt(l**2 - (a * xp.sin(th)) ** 2)


def clearance_volume(geom: EngineGeometry, compression_ratio=None):
    """V_c = V_d/(CR - 1) [m^3] (``compression_ratio`` overrides the geometry's)."""
    cr = geom.compression_ratio if compression_ratio is None else compression_ratio
    vd = np.pi * geom.bore_m**2 / 4.0 * geom.stroke_m
    return vd / (cr - 1.0)


def displacement(geom: EngineGeometry):
    """V_d = pi B^2 S / 4 [m^3]."""
    return np.pi * geom.bore_m**2 / 4.0 * geom.stroke_m


def volume(theta_deg, geom: EngineGeometry, compression_ratio=None):
    """Cylinder volume V(theta) [m^3], spec 04 §4.2."""
    ap = np.pi * geom.bore_m**2 / 4.0
    return clearance_volume(geom, compression_ratio) + ap * piston_position(theta_deg, geom)


def dvolume_dtheta(theta_deg, geom: EngineGeometry):
    """dV/dtheta [m^3 per degree] (analytic derivative of :func:`volume`; independent of CR)."""
    xp = array_namespace(theta_deg, geom)
    th = xp.asarray(theta_deg) * DEG
    a, l = geom.stroke_m / 2.0, geom.conrod_m
    ap = np.pi * geom.bore_m**2 / 4.0
    s, c = xp.sin(th), xp.cos(th)
    return ap * a * s * (1.0 + a * c / xp.sqrt(l**2 - (a * s) ** 2)) * DEG


def wall_area(theta_deg, geom: EngineGeometry, compression_ratio=None):
    """Heat-transfer area A(theta) = 2 pi B^2/4 + pi B (x(theta) + V_c/(pi B^2/4)) [m^2] (flat head and piston)."""
    ap = np.pi * geom.bore_m**2 / 4.0
    vc = clearance_volume(geom, compression_ratio)
    return 2.0 * ap + np.pi * geom.bore_m * (piston_position(theta_deg, geom) + vc / ap)


def mean_piston_speed(geom: EngineGeometry, speed_rpm):
    """Mean piston speed 2 S n / 60 [m/s]."""
    return 2.0 * geom.stroke_m * speed_rpm / 60.0

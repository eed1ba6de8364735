"""Constant-property ideal gases: the :class:`Gas` pytree and the air/exhaust defaults (spec 01 §1.5).

Map corrections and the grey-box groups use constant properties unless a map says otherwise
(spec 01 §1.5). Temperature-dependent properties are in :mod:`jturbo.thermo.nasa`.
"""

from __future__ import annotations

from typing import NamedTuple

from jturbo.arrays import asarray

#: universal gas constant [J/(mol K)] (CODATA 2018, exact)
R_UNIVERSAL = 8.314462618

#: air: specific gas constant [J/(kg K)] and specific heat at constant pressure [J/(kg K)] (spec 01 §1.5)
R_AIR = 287.05
CP_AIR = 1005.0
#: k = cp / cv = cp / (cp - R) = 1005 / 717.95 = 1.39982 (spec: "k = 1.4 at map temperatures")
K_AIR = CP_AIR / (CP_AIR - R_AIR)

#: exhaust gas defaults (spec 01 §1.5: R 287-290, cp 1100-1200, k 1.33-1.36): R = 288, cp = 1150 J/(kg K)
R_EXHAUST = 288.0
CP_EXHAUST = 1150.0
#: k = 1150 / (1150 - 288) = 1150 / 862 = 1.33411
K_EXHAUST = CP_EXHAUST / (CP_EXHAUST - R_EXHAUST)


class Gas(NamedTuple):
    """Calorically perfect ideal gas, a JAX pytree with leaves ``R`` and ``cp``.

    Attributes:
        R: specific gas constant [J/(kg K)].
        cp: specific heat at constant pressure [J/(kg K)].

    ``k`` (= cp/cv) and ``cv`` are derived, so a fit can treat ``R`` and ``cp`` as parameters and the
    ratio of specific heats stays consistent with them. Leaves may be arrays (broadcasting).
    """

    R: float
    cp: float

    @property
    def cv(self):
        """Specific heat at constant volume cv = cp - R [J/(kg K)]."""
        return asarray(self.cp) - asarray(self.R)

    @property
    def k(self):
        """Ratio of specific heats k = cp / cv = cp / (cp - R) [-]."""
        return asarray(self.cp) / self.cv

    @classmethod
    def from_k(cls, R, k) -> "Gas":
        """Gas with given R [J/(kg K)] and k [-]: cp = k R / (k - 1)."""
        return cls(R=R, cp=k * R / (k - 1.0))


#: air at map temperatures (R = 287.05, cp = 1005 J/(kg K), k = 1.3998)
AIR = Gas(R=R_AIR, cp=CP_AIR)
#: typical diesel exhaust at turbine inlet (R = 288, cp = 1150 J/(kg K), k = 1.3341)
EXHAUST = Gas(R=R_EXHAUST, cp=CP_EXHAUST)

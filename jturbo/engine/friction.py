"""Chen-Flynn friction mean effective pressure (issue 21), pure JAX.

    FMEP = A + B p_max + C v_p + D v_p^2          [Pa]   (Chen & Flynn, SAE 650733)

p_max the peak cylinder pressure [Pa], v_p = 2 S N / 60 the mean piston speed [m/s]. Defaults are the
commonly quoted constants A = 0.137 bar, B = 0.005 (p_max in bar -> 0.005 Pa/Pa), C = 0.162 bar s/m,
D = 0; they are parameters (fit them to motoring data of the engine at hand).
"""

from __future__ import annotations

from typing import NamedTuple


class ChenFlynn(NamedTuple):
    """Chen-Flynn constants: A [Pa], B [-] (per Pa of p_max), C [Pa s/m], D [Pa s^2/m^2]."""

    A_Pa: float = 0.137e5
    B: float = 0.005
    C_Pa_s_m: float = 0.162e5
    D_Pa_s2_m2: float = 0.0

    def fmep(self, p_max_Pa, mean_piston_speed_m_s):
        """FMEP [Pa]."""
        v = mean_piston_speed_m_s
        return self.A_Pa + self.B * p_max_Pa + self.C_Pa_s_m * v + self.D_Pa_s2_m2 * v * v

"""Physical and system constants, defined once (other modules import or re-export these)."""

from __future__ import annotations

C_MPS = 299_792_458.0
"""Speed of light in vacuum (exact, IS-GPS-200)."""

OMEGA_E_WGS84_RPS = 7.2921151467e-5
"""Earth rotation rate of WGS-84 / IS-GPS-200 (also used by Galileo), rad/s."""

OMEGA_E_BDS_RPS = 7.292115e-5
"""Earth rotation rate of CGCS2000 (BDS ICD) and PZ-90 (GLONASS ICD), rad/s."""

SECONDS_PER_WEEK = 604800.0

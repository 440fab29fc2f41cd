"""WGS-84 Earth model in the local-level ENU navigation frame (MODEL.md Eqs. 2, 3, 7).

Latitude ``lat`` and longitude in rad, height ``h`` in m above the ellipsoid, velocities
``v_enu = [V_E, V_N, V_U]`` in m/s. The functions take plain floats so that the per-sample
strapdown loop can call them without numpy overhead; the ``*_enu`` helpers return arrays.
"""
from __future__ import annotations

import math

import numpy as np

#: WGS-84 semi-major axis, m.
A = 6378137.0
#: WGS-84 flattening.
FLATTENING = 1.0 / 298.257223563
#: First eccentricity squared.
E2 = FLATTENING * (2.0 - FLATTENING)
#: Earth rotation rate, rad/s.
OMEGA_IE = 7.292115e-5
#: Somigliana normal gravity at the equator, m/s^2, and its latitude constant (WGS-84).
_G_EQUATOR = 9.7803253359
_K_SOMIGLIANA = 0.00193185265241


def radii(lat: float) -> tuple[float, float]:
    """Meridian radius R_M and prime-vertical radius R_N at geodetic latitude ``lat`` (rad), m."""
    s2 = math.sin(lat) ** 2
    w = 1.0 - E2 * s2
    r_n = A / math.sqrt(w)
    return r_n * (1.0 - E2) / w, r_n


def gravity(lat: float, h: float) -> float:
    """Magnitude of normal gravity, m/s^2: Somigliana on the ellipsoid, second-order free-air
    correction with height ``h`` (m); the vector in ENU is ``[0, 0, -g]``."""
    s2 = math.sin(lat) ** 2
    g0 = _G_EQUATOR * (1.0 + _K_SOMIGLIANA * s2) / math.sqrt(1.0 - E2 * s2)
    return g0 - (3.0877e-6 - 4.4e-9 * s2) * h + 7.2e-14 * h * h


def earth_rate_enu(lat: float) -> np.ndarray:
    """Earth rate omega_ie^n in ENU, rad/s (Eq. 2)."""
    return np.array([0.0, OMEGA_IE * math.cos(lat), OMEGA_IE * math.sin(lat)])


def transport_rate_enu(lat: float, h: float, v_enu) -> np.ndarray:
    """Transport rate omega_en^n in ENU, rad/s (Eq. 3), with R_M + h and R_N + h."""
    r_m, r_n = radii(lat)
    v_e, v_n = float(v_enu[0]), float(v_enu[1])
    return np.array([-v_n / (r_m + h), v_e / (r_n + h), v_e * math.tan(lat) / (r_n + h)])


def nav_rate_enu(lat: float, h: float, v_enu) -> np.ndarray:
    """omega_in^n = omega_ie^n + omega_en^n in ENU, rad/s (Eq. 7)."""
    return earth_rate_enu(lat) + transport_rate_enu(lat, h, v_enu)


def geodetic_to_ecef(lat: float, lon: float, h: float) -> np.ndarray:
    """WGS-84 geodetic (rad, rad, m) to ECEF (m)."""
    r_n = radii(lat)[1]
    cl = math.cos(lat)
    return np.array([(r_n + h) * cl * math.cos(lon), (r_n + h) * cl * math.sin(lon),
                     (r_n * (1.0 - E2) + h) * math.sin(lat)])


def ecef_to_enu_matrix(lat: float, lon: float) -> np.ndarray:
    """Rotation from ECEF to the local ENU axes at (lat, lon) (rad)."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def local_enu(lat: float, lon: float, h: float, origin) -> np.ndarray:
    """Position (m) in the local ENU frame whose origin is ``origin = (lat0, lon0, h0)``."""
    lat0, lon0, h0 = origin
    d = geodetic_to_ecef(lat, lon, h) - geodetic_to_ecef(lat0, lon0, h0)
    return ecef_to_enu_matrix(lat0, lon0) @ d


def position_error_enu(lat: float, lon: float, h: float, lat_ref: float, lon_ref: float,
                       h_ref: float) -> np.ndarray:
    """Small geodetic difference (rad, rad, m) expressed as east/north/up metres at the reference."""
    r_m, r_n = radii(lat_ref)
    return np.array([(lon - lon_ref) * (r_n + h_ref) * math.cos(lat_ref),
                     (lat - lat_ref) * (r_m + h_ref), h - h_ref])

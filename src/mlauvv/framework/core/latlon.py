"""UTM -> WGS84 latitude/longitude (inverse of :func:`mlauvv.framework.core.utm.latlon_to_utm`).

Krüger's series in the third flattening ``n`` to order n^6 (Karney 2011, "Transverse Mercator
with an accuracy of a few nanometres", eq. 36 for the beta coefficients, eqs. 19-21 for the
conformal-latitude inversion by Newton's method): sub-millimetre within a UTM zone.
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.errors import InputError

# The ellipsoid and projection constants of the forward transform, so the pair stays inverse.
from mlauvv.framework.core.utm import _E0, _F, _K0, _N, _N0_SOUTH, _RECT

_E2 = _F * (2.0 - _F)
_E = math.sqrt(_E2)
_n = _N
_BETA = (
    _n / 2 - 2 * _n**2 / 3 + 37 * _n**3 / 96 - _n**4 / 360 - 81 * _n**5 / 512
    + 96199 * _n**6 / 604800,
    _n**2 / 48 + _n**3 / 15 - 437 * _n**4 / 1440 + 46 * _n**5 / 105
    - 1118711 * _n**6 / 3870720,
    17 * _n**3 / 480 - 37 * _n**4 / 840 - 209 * _n**5 / 4480 + 5569 * _n**6 / 90720,
    4397 * _n**4 / 161280 - 11 * _n**5 / 504 - 830251 * _n**6 / 7257600,
    4583 * _n**5 / 161280 - 108847 * _n**6 / 3991680,
    20648693 * _n**6 / 638668800,
)  # fmt: skip


def utm_to_latlon(
    easting: np.ndarray | float, northing: np.ndarray | float, *, zone: int, north: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 ``(lat, lon)`` degrees of UTM ``(easting, northing)`` metres in ``zone``.

    Accepts scalars or arrays (float64 out, same shape).
    """
    if not 1 <= int(zone) <= 60:
        raise InputError(f"UTM zone must be 1..60, got {zone}")
    e = np.asarray(easting, dtype=float)
    n = np.asarray(northing, dtype=float) - (0.0 if north else _N0_SOUTH)
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(n))):
        raise InputError("UTM coordinates must be finite")
    xi = n / (_K0 * _RECT)
    eta = (e - _E0) / (_K0 * _RECT)
    xi_p, eta_p = xi.copy(), eta.copy()
    for j, b in enumerate(_BETA, start=1):
        xi_p = xi_p - b * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
        eta_p = eta_p - b * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
    tau_p = np.sin(xi_p) / np.sqrt(np.sinh(eta_p) ** 2 + np.cos(xi_p) ** 2)
    lam = np.arctan2(np.sinh(eta_p), np.cos(xi_p))
    tau = tau_p.copy()
    for _ in range(6):  # Newton on tau' (tau): converges to machine precision in 2-3 steps
        sig = np.sinh(_E * np.arctanh(_E * tau / np.sqrt(1 + tau * tau)))
        tp = tau * np.sqrt(1 + sig * sig) - sig * np.sqrt(1 + tau * tau)
        dtau = (
            (tau_p - tp)
            / np.sqrt(1 + tp * tp)
            * (1 + (1 - _E2) * tau * tau)
            / ((1 - _E2) * np.sqrt(1 + tau * tau))
        )
        tau = tau + dtau
    lat = np.degrees(np.arctan(tau))
    lon0 = (int(zone) - 1) * 6 - 180 + 3
    lon = lon0 + np.degrees(lam)
    return lat, lon

"""Frame and naming conventions, stated once.

Frames
------
``i``   Inertial: ICRF/J2000 equatorial axes. Its origin is named in each variable.
``b``   Spacecraft body frame, origin at the centre of mass (the paper's frame sc).
``sb``  Small-body (asteroid) centred, inertial axes.

Names of vectors
----------------
``r_<to>_<from>_<frame>``: position of ``<to>`` relative to ``<from>`` in components of ``<frame>``.
    ``r_sc_sun_i``: spacecraft from the Sun, inertial components.
    ``r_sc_sb_i``:  spacecraft from the small body, inertial components.
``v_<to>_<from>_<frame>``: the matching velocity (time derivative in the inertial frame).
``omega_b``: spacecraft angular velocity with respect to inertial, body components [rad/s].
    (The paper calls it "expressed in the inertial frame"; its dynamics eq:att-dynamics-lf are
    written in body components, which is what this toolkit uses throughout.)
``R_i_b``: rotation matrix taking body components to inertial components: ``v_i = R_i_b @ v_b``.
``q_i_b``: the matching quaternion; its convention lives in :mod:`sim.models.quaternion`.

Units are SI. A name carries its unit where it is not SI or could be misread (``capacity_wh``,
``eirp_dbw``, ``range_km``, ``angle_deg``).

Time is TDB seconds since J2000.0 (``t_s``); one :class:`sim.clock.Clock` drives a run.
"""

from __future__ import annotations

import math

import numpy as np

from sim.models import portable
from sim.models.constants import OBLIQUITY_J2000_RAD

#: Rotation from ecliptic-J2000 components to equatorial-J2000 (ICRF) components: a rotation by
#: the obliquity about the x axis (Vallado 2013, eq. 3-52 with epsilon = 23.439 deg).
_c, _s = math.cos(OBLIQUITY_J2000_RAD), math.sin(OBLIQUITY_J2000_RAD)
R_EQ_ECL: np.ndarray = np.array([[1.0, 0.0, 0.0], [0.0, _c, -_s], [0.0, _s, _c]])
R_EQ_ECL.setflags(write=False)


def unit(v: np.ndarray) -> np.ndarray:
    """Unit vector along ``v``; raises ValueError on a zero vector rather than returning NaN."""
    v = np.asarray(v, dtype=float)
    n = portable.norm(v.ravel())
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"cannot normalise vector {v!r}: zero or non-finite norm")
    return v / n


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``v^x`` with ``skew(a) @ b == cross(a, b)`` (paper, sec:attitude-lf)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def as_rotation(R_i_b: np.ndarray) -> np.ndarray:
    """``R_i_b`` as a C-contiguous float (3, 3) array, for a compiled kernel (which checks the
    entries are finite). Raises ValueError on another shape."""
    R = np.ascontiguousarray(R_i_b, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R_i_b must have shape (3, 3), got {R.shape}")
    return R


def position_rotation_pairs(
    r_i: np.ndarray, R_i_b: np.ndarray, name: str
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 3) and rotations (N, 3, 3), C-contiguous floats, broadcast to one N, for the
    batched kernels (which check the entries). Raises ValueError on wrong shapes, naming
    ``name`` for the positions."""
    r = np.asarray(r_i, dtype=float)
    R = np.asarray(R_i_b, dtype=float)
    if r.ndim not in (1, 2) or r.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (N, 3) or (3,), got {r.shape}")
    if R.ndim not in (2, 3) or R.shape[-2:] != (3, 3):
        raise ValueError(f"R_i_b must have shape (N, 3, 3) or (3, 3), got {R.shape}")
    n = r.shape[0] if r.ndim == 2 else (R.shape[0] if R.ndim == 3 else 1)
    if (r.ndim == 2 and r.shape[0] != n) or (R.ndim == 3 and R.shape[0] != n):
        raise ValueError(f"{name} {r.shape} and R_i_b {R.shape} must have the same leading axis")
    if r.ndim == 1:
        r = np.broadcast_to(r, (n, 3))
    if R.ndim == 2:
        R = np.broadcast_to(R, (n, 3, 3))
    return np.ascontiguousarray(r), np.ascontiguousarray(R)

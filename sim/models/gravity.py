"""Gravity: point-mass force, its gradient, third-body perturbation, gravity-gradient torque.

Paper, appendix appx:gravity. Sign convention throughout: ``r_sc_body_i`` is the spacecraft
FROM the attracting body (the paper's ``r_b->cm``), so the acceleration is ``-mu r / |r|^3``.

Gravity-gradient torque: :class:`MassCells` (point masses whose second moments equal those of
the bus cuboid and the wing plates, built by :func:`cuboid_mass_cells` and
:func:`plate_mass_cells`) with :func:`gravity_gradient_torque_cells` (eq:gravity-net-torque-approx
with per-cell masses), the analytic first-order torque :func:`gravity_gradient_torque_analytic`,
and the paper's equal-mass cuboid cells (:func:`cuboid_cells_b`,
:func:`gravity_gradient_torque_cuboid`), kept for existing callers.

Validation is kept cheap (these run ~1e6 times per simulated day): a vector's non-finite entries
are caught through its squared norm, which is NaN or inf whenever any entry is.

The torque over cells is computed by compiled kernels at the bottom of this module
(:func:`gg_torque_kernel`, batched over (position, attitude) pairs by
:func:`gg_torque_batch_kernel`; DESIGN.md, "Fast where it runs often"):
:func:`gravity_gradient_torque_cells`, :func:`gravity_gradient_torque_cells_batch` and
:func:`gravity_gradient_torque_cuboid` check their inputs and call them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np

from sim.models import portable
from sim.models.frames import as_rotation, position_rotation_pairs
from sim.models.summation import two_sum

__all__ = [
    "MassCells",
    "cuboid_cells_b",
    "cuboid_inertia_b",
    "cuboid_mass_cells",
    "gg_torque_batch_kernel",
    "gg_torque_kernel",
    "gravity_gradient_torque_analytic",
    "gravity_gradient_torque_cells",
    "gravity_gradient_torque_cells_batch",
    "gravity_gradient_torque_cuboid",
    "plate_mass_cells",
    "point_mass_acceleration",
    "point_mass_force",
    "point_mass_gradient",
    "third_body_acceleration",
    "third_body_gradient",
]


def _xyz(v: np.ndarray, name: str) -> tuple[float, float, float, float]:
    """Components and squared norm ``(x, y, z, |v|^2)`` of a 3-vector as Python floats.

    Python floats rather than numpy: on 3-vectors numpy's per-call overhead (~1 us per
    operation) dominates the arithmetic, and these functions run ~1e6 times per simulated day.
    Raises ValueError on a wrong shape or a non-finite entry (then |v|^2 is NaN or inf).
    """
    if isinstance(v, np.ndarray):
        if v.shape != (3,):
            raise ValueError(f"{name} must have shape (3,), got {v.shape}")
        x, y, z = (float(c) for c in v.tolist())
    else:
        try:
            x, y, z = (float(c) for c in v)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a sequence of 3 numbers, got {v!r}") from None
    r2 = x * x + y * y + z * z
    if not math.isfinite(r2):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return x, y, z, r2


def _position(v: np.ndarray, name: str) -> tuple[float, float, float, float]:
    """Like :func:`_xyz` but also refuses the zero vector (the field is singular there)."""
    out = _xyz(v, name)
    if out[3] == 0.0:
        raise ValueError(f"{name} must be non-zero (point-mass field is singular at the body)")
    return out


def _gm(gm: float, name: str = "gm") -> float:
    g = float(gm)
    if not (math.isfinite(g) and g >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0 [m^3/s^2], got {gm!r}")
    return g


def _mass(mass_kg: float) -> float:
    m = float(mass_kg)
    if not (math.isfinite(m) and m > 0.0):
        raise ValueError(f"mass_kg must be finite and > 0, got {mass_kg!r}")
    return m


def _body_position(r_sc_body_i: np.ndarray, R_i_b: np.ndarray) -> np.ndarray:
    """``R_i_b^T r`` (the position in body axes), validating both arguments."""
    _position(r_sc_body_i, "r_sc_body_i")
    R = np.asarray(R_i_b, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R_i_b must have shape (3, 3), got {R.shape}")
    p = portable.matTvec(R, np.asarray(r_sc_body_i, dtype=float))
    if not math.isfinite(portable.dot(p, p)):
        raise ValueError("R_i_b must be finite")
    return p


def _gradient(x: float, y: float, z: float, r2: float, g: float) -> np.ndarray:
    k0 = g / (r2 * math.sqrt(r2))
    k1 = 3.0 * k0 / r2
    xy, xz, yz = k1 * x * y, k1 * x * z, k1 * y * z
    return np.array(
        [[k1 * x * x - k0, xy, xz], [xy, k1 * y * y - k0, yz], [xz, yz, k1 * z * z - k0]]
    )


# --- point mass ----------------------------------------------------------------------------


def point_mass_acceleration(r_sc_body_i: np.ndarray, gm: float) -> np.ndarray:
    """Point-mass gravity acceleration ``-mu r / |r|^3`` [m/s^2] (eq:gravity-force-far / m_sc).

    ``r_sc_body_i``: spacecraft from the attracting body [m]; ``gm``: body's GM [m^3/s^2].
    """
    x, y, z, r2 = _position(r_sc_body_i, "r_sc_body_i")
    k = -_gm(gm) / (r2 * math.sqrt(r2))
    return np.array([k * x, k * y, k * z])


def point_mass_force(r_sc_body_i: np.ndarray, gm: float, mass_kg: float) -> np.ndarray:
    """Point-mass gravity force on the spacecraft [N] (eq:gravity-force-far)."""
    return _mass(mass_kg) * point_mass_acceleration(r_sc_body_i, gm)


def point_mass_gradient(r_sc_body_i: np.ndarray, gm: float) -> np.ndarray:
    """Gravity gradient ``da/dr = 3 mu r r^T / |r|^5 - mu I / |r|^3`` [1/s^2] (3x3).

    Paper, sec:navigation (the partials making up F^nav); Montenbruck & Gill 2000, eq. 7.56.
    Symmetric and traceless (Laplace's equation outside the body).
    """
    x, y, z, r2 = _position(r_sc_body_i, "r_sc_body_i")
    return _gradient(x, y, z, r2, _gm(gm))


# --- third body ----------------------------------------------------------------------------


def third_body_acceleration(
    r_sc_center_i: np.ndarray, r_body_center_i: np.ndarray, gm_body: float
) -> np.ndarray:
    """Perturbing acceleration of a third body on motion about a (moving) centre [m/s^2].

    ``gm ((r_b - r)/|r_b - r|^3 - r_b/|r_b|^3)``: direct attraction of the spacecraft minus the
    attraction of the centre of integration (indirect term). Vallado 2013, eq. 8-36; Montenbruck
    & Gill 2000, eq. 3.37. ``r_sc_center_i`` is the spacecraft and ``r_body_center_i`` the
    perturbing body, both from the centre of integration [m]. The spacecraft may sit at the
    centre (``r_sc_center_i = 0``), where the two terms cancel exactly.
    """
    x, y, z, _ = _xyz(r_sc_center_i, "r_sc_center_i")
    bx, by, bz, b2 = _position(r_body_center_i, "r_body_center_i")
    g = _gm(gm_body, "gm_body")
    dx, dy, dz = bx - x, by - y, bz - z
    d2 = dx * dx + dy * dy + dz * dz
    if d2 == 0.0:
        raise ValueError("r_sc_center_i coincides with r_body_center_i (singular field)")
    kd = g / (d2 * math.sqrt(d2))
    kb = g / (b2 * math.sqrt(b2))
    return np.array([kd * dx - kb * bx, kd * dy - kb * by, kd * dz - kb * bz])


def third_body_gradient(
    r_sc_center_i: np.ndarray, r_body_center_i: np.ndarray, gm_body: float
) -> np.ndarray:
    """``d(third_body_acceleration)/d(r_sc_center_i)`` (3x3) [1/s^2].

    The indirect term does not depend on the spacecraft, so this is the point-mass gradient at
    the spacecraft's position from the perturbing body, ``r_sc_center - r_body_center``.
    """
    x, y, z, _ = _xyz(r_sc_center_i, "r_sc_center_i")
    bx, by, bz, _ = _position(r_body_center_i, "r_body_center_i")
    g = _gm(gm_body, "gm_body")
    dx, dy, dz = x - bx, y - by, z - bz
    d2 = dx * dx + dy * dy + dz * dz
    if d2 == 0.0:
        raise ValueError("r_sc_center_i coincides with r_body_center_i (singular field)")
    return _gradient(dx, dy, dz, d2, g)


# --- cuboid geometry -----------------------------------------------------------------------


def _dims(dims_m: np.ndarray) -> np.ndarray:
    d = np.asarray(dims_m, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise ValueError(f"dims_m must be 3 finite lengths > 0 [m], got {dims_m!r}")
    return d


def cuboid_cells_b(dims_m: np.ndarray, k: int) -> np.ndarray:
    """Centres (k^3, 3) [m] of the K^3 equal cells of a uniform cuboid, from its centre of mass.

    Paper, appx:gravity-torque: K partitions along each body axis. ``dims_m`` are the edge
    lengths along body x, y, z. Computed once per spacecraft, outside the loop.
    """
    d = _dims(dims_m)
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"k must be an integer >= 1, got {k!r}")
    frac = (np.arange(k) + 0.5) / k - 0.5  # cell-centre fractions in (-1/2, 1/2)
    gx, gy, gz = np.meshgrid(frac * d[0], frac * d[1], frac * d[2], indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])


def cuboid_inertia_b(mass_kg: float, dims_m: np.ndarray) -> np.ndarray:
    """Inertia tensor [kg m^2] of a uniform cuboid about its centre of mass, body axes.

    ``diag(m/12 (b^2 + c^2), m/12 (a^2 + c^2), m/12 (a^2 + b^2))`` for edges (a, b, c).
    (The K^3 point-mass cells of :func:`cuboid_cells_b` have ``(1 - 1/K^2)`` times this.)
    """
    m = _mass(mass_kg)
    a2, b2, c2 = _dims(dims_m) ** 2
    return (m / 12.0) * np.diag([b2 + c2, a2 + c2, a2 + b2])


# --- mass cells with exact second moments -------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)  # a copy, so the caller's array cannot alias ours
    a.setflags(write=False)
    return a


def _cells_k(k: int) -> int:
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 2:
        raise ValueError(
            f"k must be an integer >= 2 (one point per axis has no second moment), got {k!r}"
        )
    return int(k)


def _vec3(v: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return a


def _exact_moment_fractions(k: int) -> np.ndarray:
    """K points per unit length whose second moment is that of the uniform segment, 1/12.

    The K equal cells' centres ``(i + 1/2)/K - 1/2`` have mean square ``(1 - 1/K^2)/12``;
    scaled by ``K / sqrt(K^2 - 1)`` about the centre they have exactly ``1/12``. They stay inside
    the segment: the outermost sits at ``1/2 sqrt((K - 1)/(K + 1))``.
    """
    frac = (np.arange(k) + 0.5) / k - 0.5
    return frac * (k / math.sqrt(k * k - 1.0))


@dataclass(frozen=True, eq=False)
class MassCells:
    """Point masses standing in for the spacecraft's mass distribution (gravity-gradient torque).

    ``masses_kg`` (N,) cell masses [kg], each finite and > 0; ``positions_b`` (N, 3) cell
    positions [m] from the spacecraft's centre of mass, body axes. Build them with
    :func:`cuboid_mass_cells` and :func:`plate_mass_cells`, join them with :meth:`concatenate`,
    and, if the parts were placed about some other reference point, move the origin to the
    cells' own centre of mass with :meth:`recentred`.

    Accepts lists; stores read-only float arrays and the products the torque kernel needs.
    ``eq=False``: equality is identity (arrays have no single truth value).
    """

    masses_kg: np.ndarray
    positions_b: np.ndarray
    #: m_k c_k (N, 3) [kg m].
    moments_kg_m: np.ndarray = field(init=False, repr=False)
    #: sum_k m_k c_k (3,) [kg m], each component summed with math.fsum.
    moment_sum_kg_m: np.ndarray = field(init=False, repr=False)
    #: |c_k|^2 (N,) [m^2].
    radii2_m2: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = np.atleast_1d(np.asarray(self.masses_kg, dtype=float))
        if m.ndim != 1 or m.size < 1:
            raise ValueError(f"masses_kg must be a 1-D sequence of N >= 1 masses, got {m.shape}")
        if not np.all(np.isfinite(m)) or np.any(m <= 0.0):
            raise ValueError(f"masses_kg must be finite and > 0 [kg], got {m!r}")
        c = np.asarray(self.positions_b, dtype=float)
        if c.shape != (m.size, 3):
            raise ValueError(f"positions_b must have shape ({m.size}, 3), got {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError("positions_b must be finite")
        mc = m[:, None] * c
        object.__setattr__(self, "masses_kg", _readonly(m))
        object.__setattr__(self, "positions_b", _readonly(c))
        object.__setattr__(self, "moments_kg_m", _readonly(mc))
        object.__setattr__(
            self, "moment_sum_kg_m", _readonly([math.fsum(mc[:, j].tolist()) for j in range(3)])
        )
        object.__setattr__(self, "radii2_m2", _readonly(portable.rowdot(c, c)))

    def __len__(self) -> int:
        return int(self.masses_kg.size)

    @property
    def total_mass_kg(self) -> float:
        """Sum of the cell masses [kg]."""
        return math.fsum(self.masses_kg.tolist())

    def center_of_mass_b(self) -> np.ndarray:
        """``sum m_k c_k / sum m_k`` [m], body axes (zero when the cells are about their CoM)."""
        return self.moment_sum_kg_m / self.total_mass_kg

    def inertia_b(self) -> np.ndarray:
        """Inertia tensor about the origin [kg m^2], body axes: ``sum m_k (|c_k|^2 I - c_k c_k^T)``.

        About the centre of mass when the positions are from it (as they should be).
        """
        # The second moment sum m c c^T, each entry an exactly rounded sum (math.fsum): the same
        # on every CPU and in any order of the cells (BLAS's order depends on the CPU).
        c, mc = self.positions_b, self.moments_kg_m
        J2 = np.array(
            [[math.fsum((c[:, i] * mc[:, j]).tolist()) for j in range(3)] for i in range(3)]
        )
        J2 = 0.5 * (J2 + J2.T)
        return np.trace(J2) * np.eye(3) - J2

    def recentred(self) -> MassCells:
        """The same cells with positions from their own centre of mass."""
        return MassCells(self.masses_kg, self.positions_b - self.center_of_mass_b())

    @staticmethod
    def concatenate(*groups: MassCells) -> MassCells:
        """One ``MassCells`` holding all cells of ``groups`` (e.g. a bus and its wings).

        Positions are kept as they are: give every group about the same origin.
        """
        if not groups or not all(isinstance(g, MassCells) for g in groups):
            raise ValueError("groups must be one or more MassCells")
        return MassCells(
            np.concatenate([g.masses_kg for g in groups]),
            np.concatenate([g.positions_b for g in groups]),
        )


def cuboid_mass_cells(
    mass_kg: float,
    dims_m: Sequence[float] | np.ndarray,
    center_b: Sequence[float] | np.ndarray,
    k: int,
) -> MassCells:
    """K^3 equal point masses with exactly the second moments of a uniform cuboid.

    ``mass_kg`` [kg]; ``dims_m``: edges along body x, y, z [m]; ``center_b`` [m]: the cuboid's
    centre from the spacecraft's CoM, body axes; ``k >= 2`` points per axis.

    Paper, appx:gravity-torque, splits the cuboid into K^3 equal cells with a point mass at each
    cell centre; those points have only ``(1 - 1/K^2)`` of the cuboid's second moment (11 % low
    for K = 3), so the torque comes out that much low. Here the grid is stretched about the
    cuboid's centre by ``K / sqrt(K^2 - 1)`` along each axis, which makes each axis's mean square
    ``L^2/12``, the uniform cuboid's; the grid being a product, the mixed moments stay zero.
    So ``inertia_b()`` equals ``cuboid_inertia_b(mass_kg, dims_m)`` (plus the parallel-axis term
    of ``center_b``) to rounding, and the odd moments about the centre vanish as for the solid.
    The first difference from the solid is in the fourth moments, a relative (l/r)^2 in the torque.
    """
    m = _mass(mass_kg)
    d = _dims(dims_m)
    c0 = _vec3(center_b, "center_b")
    kk = _cells_k(k)
    f = _exact_moment_fractions(kk)
    gx, gy, gz = np.meshgrid(f * d[0], f * d[1], f * d[2], indexing="ij")
    pos = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()]) + c0
    return MassCells(np.full(kk**3, m / kk**3), pos)


def plate_mass_cells(
    mass_kg: float,
    span_m: float,
    chord_m: float,
    center_b: Sequence[float] | np.ndarray,
    span_axis_b: Sequence[float] | np.ndarray,
    chord_axis_b: Sequence[float] | np.ndarray,
    k: int,
) -> MassCells:
    """K^2 equal point masses with exactly the second moments of a uniform thin rectangular plate.

    ``mass_kg`` [kg]; ``span_m``, ``chord_m`` [m]: the edges along ``span_axis_b`` and
    ``chord_axis_b`` (body axes, normalised here, must be perpendicular); ``center_b`` [m]: the
    plate's centre from the spacecraft's CoM, body axes; ``k >= 2`` points per edge. Zero
    thickness: about its centre the plate has ``m span^2/12`` about the chord axis,
    ``m chord^2/12`` about the span axis and their sum about the normal, no products of
    inertia in those axes. The same ``K / sqrt(K^2 - 1)`` stretch as :func:`cuboid_mass_cells`
    makes the K^2 points' second moments exactly these.
    """
    m = _mass(mass_kg)
    lengths = []
    for name, v in (("span_m", span_m), ("chord_m", chord_m)):
        x = float(v)
        if not (math.isfinite(x) and x > 0.0):
            raise ValueError(f"{name} must be finite and > 0 [m], got {v!r}")
        lengths.append(x)
    c0 = _vec3(center_b, "center_b")
    axes = []
    for name, v in (("span_axis_b", span_axis_b), ("chord_axis_b", chord_axis_b)):
        a = _vec3(v, name)
        n = portable.norm(a)
        if n == 0.0:
            raise ValueError(f"{name} must be non-zero, got {v!r}")
        axes.append(a / n)
    if abs(portable.dot(axes[0], axes[1])) > 1e-9:
        raise ValueError("span_axis_b and chord_axis_b must be perpendicular")
    kk = _cells_k(k)
    f = _exact_moment_fractions(kk)
    us, uc = np.meshgrid(f * lengths[0], f * lengths[1], indexing="ij")
    pos = c0 + np.outer(us.ravel(), axes[0]) + np.outer(uc.ravel(), axes[1])
    return MassCells(np.full(kk**2, m / kk**2), pos)


# --- gravity-gradient torque ---------------------------------------------------------------


def _array3(v: np.ndarray, name: str) -> np.ndarray:
    """``v`` as a float (3,) array for a kernel, which checks that it is finite and non-zero."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of 3 numbers, got {v!r}") from None
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    return a


def _torque_status(status: int, name: str, rows: str = "") -> None:
    """Raise the ValueError for a non-zero status of :func:`gg_torque_kernel`."""
    if status == 1:
        raise ValueError(
            f"r_sc_body_i must be finite and non-zero (the field is singular at the body){rows}"
        )
    if status == 2:
        raise ValueError(f"R_i_b must be finite{rows}")
    if status == 3:
        raise ValueError(
            f"{name} must be finite and the body must lie outside the spacecraft{rows}"
        )


def gravity_gradient_torque_cells(
    r_sc_body_i: np.ndarray, R_i_b: np.ndarray, gm: float, cells: MassCells
) -> np.ndarray:
    """Gravity-gradient torque [N m], body axes, about the CoM, summed over unequal point masses.

    eq:gravity-net-torque-approx with per-cell masses: ``T = sum_k c_k x (R_b_i F_k)``,
    ``F_k = -mu m_k r_k / |r_k|^3``, ``r_k = r + R_i_b c_k``; ``r_sc_body_i`` the spacecraft from
    the attracting body [m], inertial; ``R_i_b`` body-to-inertial; ``gm`` [m^3/s^2]; ``cells``
    positions from the spacecraft's CoM (:class:`MassCells`). With the cells of
    :func:`cuboid_mass_cells` and :func:`plate_mass_cells` the cells' inertia is the body's, so
    this converges to ``3 mu / r^3 n x I n`` (Wertz 1978, sec. 17.2; Markley & Crassidis 2014,
    eq. 3.155; :func:`gravity_gradient_torque_analytic`) as l/r -> 0, and adds the higher
    orders of eq:gravity-torque-dm (the third moments of a composite about its CoM are exact
    too, so the first error is a relative (l/r)^2).

    Evaluated in the cancellation-free form of :func:`gravity_gradient_torque_cuboid`: in body
    axes (``p = R_b_i r``), ``c_k x (p + c_k) = c_k x p``, so ``T = -mu (sum_k m_k w_k c_k) x p``
    with ``w_k = |p + c_k|^-3 = |p|^-3 (1 + expm1(-3/2 log1p(e_k)))``, ``e_k = (2 p.c_k +
    |c_k|^2)/|p|^2``. The ``|p|^-3 sum_k m_k c_k`` part (zero when the origin is the CoM; its
    rounding residual, ~ M ulp(|c|), is kept as computed) is summed exactly, once, at build.

    The arithmetic is :func:`gg_torque_kernel` (compiled); this wrapper checks its inputs.
    Over a leading axis of (position, attitude) pairs: :func:`gravity_gradient_torque_cells_batch`.
    """
    if not isinstance(cells, MassCells):
        raise ValueError(f"cells must be a MassCells instance, got {type(cells).__name__}")
    r = _array3(r_sc_body_i, "r_sc_body_i")
    R = as_rotation(R_i_b)
    out = np.empty(3)
    _torque_status(
        gg_torque_kernel(
            r,
            R,
            _gm(gm),
            cells.positions_b,
            cells.radii2_m2,
            cells.moments_kg_m,
            cells.moment_sum_kg_m,
            1.0,
            out,
        ),
        "cells",
    )
    return out


def gravity_gradient_torque_cells_batch(
    r_sc_body_i: np.ndarray, R_i_b: np.ndarray, gm: float, cells: MassCells
) -> np.ndarray:
    """:func:`gravity_gradient_torque_cells` over a leading axis (sigma points, Monte Carlo
    samples): ``r_sc_body_i`` (N, 3) [m] and ``R_i_b`` (N, 3, 3), either of them may be a single
    (3,) / (3, 3) shared by all rows. Returns (N, 3) [N m]; each row is bit for bit what
    :func:`gravity_gradient_torque_cells` gives it (:func:`gg_torque_batch_kernel`)."""
    if not isinstance(cells, MassCells):
        raise ValueError(f"cells must be a MassCells instance, got {type(cells).__name__}")
    r, R = position_rotation_pairs(r_sc_body_i, R_i_b, "r_sc_body_i")
    out = np.empty((r.shape[0], 3))
    status = np.empty(r.shape[0], dtype=np.int64)
    gg_torque_batch_kernel(
        r,
        R,
        _gm(gm),
        cells.positions_b,
        cells.radii2_m2,
        cells.moments_kg_m,
        cells.moment_sum_kg_m,
        1.0,
        out,
        status,
    )
    _batch_status(status, "cells")
    return out


def _batch_status(status: np.ndarray, name: str) -> None:
    """Raise the ValueError of the first bad row of a batch kernel's ``status``."""
    bad = np.flatnonzero(status)
    if bad.size:
        rows = f"; rows {bad[:10].tolist()}"
        _torque_status(int(status[bad[0]]), name, rows)


def gravity_gradient_torque_cuboid(
    r_sc_body_i: np.ndarray,
    R_i_b: np.ndarray,
    gm: float,
    mass_kg: float,
    cells_b: np.ndarray,
) -> np.ndarray:
    """Gravity-gradient torque [N m], body axes, summed over EQUAL point-mass cells.

    eq:gravity-net-torque-approx: ``T = sum_k c_k x (R_b_i F_k)``, ``F_k = -mu m_k r_k/|r_k|^3``,
    ``r_k = r + R_i_b c_k``, ``m_k = m / N`` with ``N = len(cells_b)`` (K^3 for a cuboid).

    Kept for existing callers. With :func:`cuboid_cells_b` (cell centres) the point masses have
    ``(1 - 1/K^2)`` of the cuboid's second moment, so the torque is that much low (11 % for
    K = 3) and the wings' mass is missing; prefer :class:`MassCells` and
    :func:`gravity_gradient_torque_cells`.

    The sum is evaluated in an algebraically identical but cancellation-free form. In body axes
    (``p = R_b_i r``), ``c_k x (p + c_k) = c_k x p`` so ``T = -mu m_k (sum_k w_k c_k) x p`` with
    ``w_k = |p + c_k|^-3``. Written naively, each term is ``~ mu m l / r^2`` while the sum is
    ``~ mu m l^2 / r^3``: at 1 au with l = 1 m that loses 11 of 16 digits. So ``w_k`` is split
    as ``|p|^-3 (1 + expm1(-3/2 log1p(e_k)))`` with ``e_k = (2 p.c_k + c_k.c_k)/|p|^2``, and the
    ``|p|^-3 sum c_k`` part (zero when the cells are centred on the CoM) is kept exactly.
    The arithmetic is :func:`gg_torque_kernel`, with unit moments and the mass as scale.
    """
    r = _array3(r_sc_body_i, "r_sc_body_i")
    R = as_rotation(R_i_b)
    g = _gm(gm)
    m = _mass(mass_kg)
    cells = np.ascontiguousarray(cells_b, dtype=float)
    if cells.ndim != 2 or cells.shape[1] != 3 or cells.shape[0] < 1:
        raise ValueError(f"cells_b must have shape (N, 3) with N >= 1, got {cells.shape}")
    radii2 = np.einsum("ij,ij->i", cells, cells)
    exact_sum = np.array([math.fsum(cells[:, j].tolist()) for j in range(3)])
    out = np.empty(3)
    status = gg_torque_kernel(r, R, g, cells, radii2, cells, exact_sum, m / cells.shape[0], out)
    _torque_status(status, "cells_b")
    return out


def gravity_gradient_torque_analytic(
    r_sc_body_i: np.ndarray, R_i_b: np.ndarray, gm: float, inertia_b: np.ndarray
) -> np.ndarray:
    """Gravity-gradient torque ``3 mu / r^3 (n x I n)`` [N m], body axes, ``n = R_b_i r / r``.

    Wertz 1978, sec. 17.2; Hughes 1986, sec. 8.1; Markley & Crassidis 2014, eq. 3.155. First
    term of the expansion of eq:gravity-torque-dm in l/r. ``n`` appears twice, so the torque is
    the same whether n points from the body to the spacecraft or back.
    """
    p = _body_position(r_sc_body_i, R_i_b)
    g = _gm(gm)
    J = np.asarray(inertia_b, dtype=float)
    if J.shape != (3, 3):
        raise ValueError(f"inertia_b must have shape (3, 3), got {J.shape}")
    px, py, pz = p.tolist()
    jx, jy, jz = portable.matvec(J, p).tolist()
    if not math.isfinite(jx * jx + jy * jy + jz * jz):  # cheaper than testing all 9 entries
        raise ValueError(f"inertia_b must be finite, got {inertia_b!r}")
    p2 = px * px + py * py + pz * pz
    # With p (not n) and 1/|p|^5 the normalisation is saved; |p| = |r| for a rotation.
    k = 3.0 * g / (p2 * p2 * math.sqrt(p2))
    return np.array([k * (py * jz - pz * jy), k * (pz * jx - px * jz), k * (px * jy - py * jx)])


# --- compiled kernels ----------------------------------------------------------------------------
#
# One kernel per model (DESIGN.md, "Fast where it runs often"): unchecked, allocation-free,
# compiled with numba (cached on disk; no fastmath, so no reassociation or fused multiply-adds),
# called by the checking wrappers above and batched over a leading axis for filters.


@numba.njit(cache=True)
def gg_torque_kernel(r, R, gm, positions, radii2, moments, moment_sum, mass_scale, out):
    """Gravity-gradient torque over point masses (the algorithm of
    :func:`gravity_gradient_torque_cells`) into ``out`` (3,) [N m], body axes.

    ``r`` (3,) the spacecraft from the body [m], inertial; ``R`` (3, 3) body-to-inertial; ``gm``
    [m^3/s^2]; ``positions`` (N, 3) cell positions c_k [m] from the CoM, body axes; ``radii2``
    (N,) ``|c_k|^2``; ``moments`` (N, 3) ``m_k c_k / s`` and ``moment_sum`` (3,) their exact sum,
    ``s = mass_scale``. Torque ``-mu s (sum_k (w_k |p|^3 - 1) m_k c_k / s + moment_sum) x p / |p|^3``
    with ``p = R^T r`` and ``w_k |p|^3 - 1 = expm1(-3/2 log1p(e_k))``, ``e_k = (2 p.c_k +
    |c_k|^2) / |p|^2`` (no cancellation when ``|c| << |p|``). The sum over the cells is
    compensated (Kahan-Babuska-Neumaier, with Knuth's TwoSum).

    Returns 0, or (``out`` then undefined) 1 if ``r`` is not finite or zero, 2 if ``p`` is not
    finite (``R`` is not), 3 if some ``e_k <= -1`` or NaN (a cell at the body's centre, or
    non-finite cells).
    """
    r0, r1, r2 = r[0], r[1], r[2]
    rr = r0 * r0 + r1 * r1 + r2 * r2
    if not (math.isfinite(rr) and rr > 0.0):
        return 1
    p0 = R[0, 0] * r0 + R[1, 0] * r1 + R[2, 0] * r2
    p1 = R[0, 1] * r0 + R[1, 1] * r1 + R[2, 1] * r2
    p2 = R[0, 2] * r0 + R[1, 2] * r1 + R[2, 2] * r2
    pp = p0 * p0 + p1 * p1 + p2 * p2
    if not math.isfinite(pp):
        return 2
    # S = sum_k dw_k m_k c_k / s + moment_sum, compensated: (s0, s1, s2) + (e0, e1, e2).
    s0, e0 = moment_sum[0], 0.0
    s1, e1 = moment_sum[1], 0.0
    s2, e2 = moment_sum[2], 0.0
    for k in range(positions.shape[0]):
        pc = positions[k, 0] * p0 + positions[k, 1] * p1 + positions[k, 2] * p2
        e = (2.0 * pc + radii2[k]) / pp
        if not e > -1.0:
            return 3
        dw = math.expm1(-1.5 * math.log1p(e))  # w_k |p|^3 - 1, accurate when |e_k| << 1
        s0, t = two_sum(s0, dw * moments[k, 0])
        e0 += t
        s1, t = two_sum(s1, dw * moments[k, 1])
        e1 += t
        s2, t = two_sum(s2, dw * moments[k, 2])
        e2 += t
    s0 += e0
    s1 += e1
    s2 += e2
    c = -gm * mass_scale / (pp * math.sqrt(pp))
    out[0] = c * (s1 * p2 - s2 * p1)
    out[1] = c * (s2 * p0 - s0 * p2)
    out[2] = c * (s0 * p1 - s1 * p0)
    return 0


@numba.njit(cache=True)
def gg_torque_batch_kernel(
    r, R, gm, positions, radii2, moments, moment_sum, mass_scale, out, status
):
    """:func:`gg_torque_kernel` over a leading axis: ``r`` (M, 3), ``R`` (M, 3, 3), ``out``
    (M, 3); ``status`` (M,) int out (0 for a good row)."""
    for j in range(r.shape[0]):
        status[j] = gg_torque_kernel(
            r[j], R[j], gm, positions, radii2, moments, moment_sum, mass_scale, out[j]
        )

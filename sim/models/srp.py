"""Solar radiation pressure: N-plate force and torque (high fidelity) and cannonball (low).

Paper, appendix appx:solar-radiation-pressure (eq:light-srp, eq:srp-angle, eq:srp-force,
eq:srp-net-force, eq:srp-torque, eq:srp-net-torque). The cannonball model is the paper's
low-fidelity choice (sec:navigation, tab:navigation-subsystem), Montenbruck & Gill 2000, eq. 3.75.

The N-plate force per plate is the standard flat-plate model with absorbed, specularly and
diffusely reflected fractions of the incoming photons (Montenbruck & Gill 2000, eq. 3.72-3.73;
the same model in Vallado 2013, ch. 8, and Wertz 1978, sec. 17.2), not the paper's eq:srp-force,
which puts all reflected momentum back along the light (``1 + r_n``, a retro-reflector): see
:func:`nplate_force_torque`. Each plate therefore carries two optical coefficients,
``specular`` (rho_s) and ``diffuse`` (rho_d), with the absorbed fraction ``1 - rho_s - rho_d``.

Geometry: every plate centre is measured from the spacecraft's centre of mass (CoM), body axes.
The builders (:func:`cuboid_plates`, :func:`box_wing_plates`) take the geometry about the bus
box's geometric centre and the CoM's position ``com_b`` from that centre, and shift.

Not modelled: eclipses, thermal re-emission, and self-shadowing of one plate by another (the
bus shading a wing) or multiple reflections between plates.

The force and torque are computed by compiled kernels at the bottom of this module
(:func:`nplate_kernel`, batched over (position, attitude) pairs by :func:`nplate_batch_kernel`;
DESIGN.md, "Fast where it runs often"): :func:`nplate_force_torque` and
:func:`nplate_force_torque_batch` check their inputs and call them. :class:`Plates` validates
what it is given; the builders, :meth:`Plates.concatenate` and :func:`turn_wings` (gimballed
wings at a new angle) assemble Plates from parts already validated and do not check them again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from numbers import Real

import numba
import numpy as np

from sim.models import portable
from sim.models.environment import srp_pressure_n_m2
from sim.models.frames import as_rotation, position_rotation_pairs
from sim.models.summation import two_sum

__all__ = [
    "GAAS_CELL_OPTICS",
    "MLI_OPTICS",
    "WING_BACK_OPTICS",
    "CannonBall",
    "Plates",
    "SurfaceOptics",
    "Wing",
    "box_wing_plates",
    "cannonball_force_i",
    "cuboid_plates",
    "nplate_batch_kernel",
    "nplate_force_torque",
    "nplate_force_torque_batch",
    "nplate_kernel",
    "plate_arms_kernel",
    "turn_wings",
]

#: Tolerance on |n| - 1 for plate normals.
_UNIT_TOL = 1e-6
#: Slack on rho_s + rho_d <= 1 (coefficients computed as 1 - alpha - ... may round above 1).
_SUM_TOL = 1e-12


def _sun_position(r_sc_sun_i: np.ndarray) -> tuple[float, float, float, float]:
    """``(x, y, z, |r|)`` as Python floats (numpy's per-call overhead dominates on 3-vectors).

    Raises ValueError on a wrong shape, a non-finite entry or the zero vector.
    """
    if isinstance(r_sc_sun_i, np.ndarray):
        if r_sc_sun_i.shape != (3,):
            raise ValueError(f"r_sc_sun_i must have shape (3,), got {r_sc_sun_i.shape}")
        x, y, z = r_sc_sun_i.astype(float, copy=False).tolist()
    else:
        try:
            x, y, z = (float(c) for c in r_sc_sun_i)
        except (TypeError, ValueError):
            raise ValueError(f"r_sc_sun_i must be 3 numbers, got {r_sc_sun_i!r}") from None
    r2 = x * x + y * y + z * z
    if not (math.isfinite(r2) and r2 > 0.0):
        raise ValueError(f"r_sc_sun_i must be finite and non-zero, got {r_sc_sun_i!r}")
    return x, y, z, math.sqrt(r2)


def _srp_pressure_n_m2(d_m: float) -> float:
    """SRP pressure ``H(d)/c`` [N/m^2] at ``d_m`` from the Sun (eq:light-irradiance, eq:light-srp).

    ``H(d) = H_1au (1 au / d)^2``: eq:light-irradiance scaled from 1 au rather than from the
    solar surface (same inverse square). The one implementation is
    :func:`sim.models.environment.srp_pressure_n_m2`.
    """
    return srp_pressure_n_m2(d_m)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)  # a copy, so the caller's array cannot alias ours
    a.setflags(write=False)
    return a


def _norm(v: np.ndarray) -> float:
    """``|v|`` of a float (3,) array (sim.models.portable: the same bits on every CPU)."""
    return portable.norm(v.ravel())


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` itself made read-only: for arrays built here that no caller holds (no copy)."""
    a.setflags(write=False)
    return a


def _coefficients(value: float | Sequence[float] | np.ndarray, n: int, name: str) -> np.ndarray:
    """A scalar or (n,) optical coefficient as an (n,) array, each finite and in [0, 1]."""
    c = np.asarray(value, dtype=float)
    if c.ndim == 0:
        c = np.full(n, float(c))
    if c.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {c.shape}")
    if not np.all((c >= 0.0) & (c <= 1.0)):  # also refuses NaN
        raise ValueError(f"{name} must lie in [0, 1], got {c!r}")
    return c


# --- optical properties --------------------------------------------------------------------


@dataclass(frozen=True)
class SurfaceOptics:
    """Optical coefficients of one surface material for SRP (Montenbruck & Gill 2000, sec. 3.4).

    ``specular`` (rho_s) and ``diffuse`` (rho_d): fractions of the incoming photons reflected
    specularly and diffusely (Lambertian); the rest, ``absorbed = 1 - rho_s - rho_d``, is absorbed.
    Each in [0, 1] and ``specular + diffuse <= 1``.
    """

    specular: float
    diffuse: float

    def __post_init__(self) -> None:
        for name in ("specular", "diffuse"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Real) or not (0.0 <= float(v) <= 1.0):
                raise ValueError(f"{name} must be a number in [0, 1], got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.specular + self.diffuse > 1.0 + _SUM_TOL:
            raise ValueError(
                f"specular + diffuse must be <= 1 (the rest is absorbed), got "
                f"{self.specular} + {self.diffuse}"
            )

    @property
    def absorbed(self) -> float:
        """Absorbed fraction ``1 - rho_s - rho_d``."""
        return max(0.0, 1.0 - self.specular - self.diffuse)


#: Bus outer multilayer insulation (aluminised-Kapton type): the GPS bus values of Fliegel,
#: Gallini & Swift 1992 (JGR 97(B1), 559), also assumed by Ziebart 2001 (PhD thesis, UEL) for
#: blocks of unknown optics: specularity rho_s/(1 - alpha) = 0.20, reflectivity 1 - alpha = 0.56,
#: i.e. rho_s = 0.112, rho_d = 0.448, alpha = 0.44 (as tabulated in the IGS box-wing tables,
#: PROPBOXW, Rodriguez-Solano). Generic: assumed for this spacecraft, not measured.
MLI_OPTICS: SurfaceOptics = SurfaceOptics(specular=0.112, diffuse=0.448)

#: Solar-array front (cover-glassed GaAs cells): alpha = 0.92, rho_s = 0.08, rho_d = 0.00, the
#: Galileo solar-array front values published in the European GNSS Service Centre's Galileo
#: satellite metadata (as tabulated in the IGS/Geoscience Australia PROPBOXW box-wing tables).
GAAS_CELL_OPTICS: SurfaceOptics = SurfaceOptics(specular=0.08, diffuse=0.0)

#: Solar-array back (CFRP substrate): alpha = 0.81, rho_s = 0.00, rho_d = 0.19, the Galileo IOV
#: solar-array back values of the same metadata (same tabulation). Assumed for this spacecraft.
WING_BACK_OPTICS: SurfaceOptics = SurfaceOptics(specular=0.0, diffuse=0.19)


# --- plates --------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Plates:
    """N flat one-sided plates describing the spacecraft's outer surface for SRP.

    Paper, subsec:srp-force, with the paper's single reflection coefficient r_n replaced by the
    standard pair (Montenbruck & Gill 2000, eq. 3.73):

    * ``areas_m2`` (N,): plate areas A_n [m^2], > 0;
    * ``normals_b`` (N, 3): outward unit normals n_n, body axes (a plate is lit only from the
      side its normal points to; model a two-sided panel as two plates with opposite normals);
    * ``centers_b`` (N, 3): centres of pressure from the spacecraft's centre of mass [m], body;
    * ``specular`` (N,) or scalar: specularly reflected fraction rho_s in [0, 1];
    * ``diffuse`` (N,) or scalar: diffusely reflected fraction rho_d in [0, 1], with
      ``specular + diffuse <= 1`` per plate (the absorbed fraction is the rest).

    Accepts lists; stores read-only float arrays, and precomputes the per-plate factors the
    force kernel needs. ``eq=False``: equality is identity (arrays have no single truth value),
    so instances stay hashable.
    """

    areas_m2: np.ndarray
    normals_b: np.ndarray
    centers_b: np.ndarray
    specular: np.ndarray
    diffuse: np.ndarray
    #: A_n (1 - rho_s) [m^2]: the along-the-light factor of eq. 3.73 (absorbed + diffuse).
    k_light_m2: np.ndarray = field(init=False, repr=False)
    #: 2 A_n rho_s [m^2]: specular factor of the normal term (multiplies cos^2).
    k_specular_m2: np.ndarray = field(init=False, repr=False)
    #: 2/3 A_n rho_d [m^2]: diffuse factor of the normal term (multiplies cos).
    k_diffuse_m2: np.ndarray = field(init=False, repr=False)
    #: c_n x n_n [m] (N, 3), body: the torque arm of the normal force term.
    c_cross_n_m: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        areas = np.atleast_1d(np.asarray(self.areas_m2, dtype=float))
        if areas.ndim != 1 or areas.size < 1:
            raise ValueError(f"areas_m2 must be a 1-D sequence of N >= 1 areas, got {areas.shape}")
        n = areas.size
        if not np.all(np.isfinite(areas)) or np.any(areas <= 0.0):
            raise ValueError(f"areas_m2 must be finite and > 0 [m^2], got {areas!r}")
        normals = np.asarray(self.normals_b, dtype=float)
        if normals.shape != (n, 3):
            raise ValueError(f"normals_b must have shape ({n}, 3), got {normals.shape}")
        norms = np.linalg.norm(normals, axis=1)
        if not np.all(np.abs(norms - 1.0) <= _UNIT_TOL):
            raise ValueError(f"normals_b must be unit vectors, got norms {norms!r}")
        centers = np.asarray(self.centers_b, dtype=float)
        if centers.shape != (n, 3):
            raise ValueError(f"centers_b must have shape ({n}, 3), got {centers.shape}")
        if not np.all(np.isfinite(centers)):
            raise ValueError("centers_b must be finite")
        spec = _coefficients(self.specular, n, "specular")
        diff = _coefficients(self.diffuse, n, "diffuse")
        over = spec + diff > 1.0 + _SUM_TOL
        if np.any(over):
            i = int(np.argmax(over))
            raise ValueError(
                f"specular + diffuse must be <= 1 for every plate (the rest is absorbed); "
                f"plate {i}: {spec[i]} + {diff[i]}"
            )
        self._set(
            _readonly(areas),
            _readonly(normals),
            _readonly(centers),
            _readonly(spec),
            _readonly(diff),
        )

    def _set(self, areas, normals, centers, spec, diff, arms=None) -> None:
        """Store the (read-only, owned) arrays and the factors derived from them; ``arms`` the
        ``c_n x n_n`` when already known (computed here otherwise)."""
        if arms is None:
            arms = np.empty_like(centers)
            plate_arms_kernel(centers, normals, arms)
        object.__setattr__(self, "areas_m2", areas)
        object.__setattr__(self, "normals_b", normals)
        object.__setattr__(self, "centers_b", centers)
        object.__setattr__(self, "specular", spec)
        object.__setattr__(self, "diffuse", diff)
        object.__setattr__(self, "k_light_m2", _frozen(areas * (1.0 - spec)))
        object.__setattr__(self, "k_specular_m2", _frozen(2.0 * areas * spec))
        object.__setattr__(self, "k_diffuse_m2", _frozen((2.0 / 3.0) * areas * diff))
        object.__setattr__(self, "c_cross_n_m", _frozen(arms))

    @classmethod
    def _validated(cls, areas, normals, centers, spec, diff, arms=None) -> Plates:
        """Plates from arrays that are valid by construction (the builders below, which check
        their own inputs, and :meth:`concatenate` of valid Plates): no re-validation. Every
        array must be owned (not aliased by a caller) or already read-only."""
        p = object.__new__(cls)
        p._set(
            _frozen(areas), _frozen(normals), _frozen(centers), _frozen(spec), _frozen(diff), arms
        )
        return p

    def __len__(self) -> int:
        return int(self.areas_m2.size)

    @property
    def absorbed(self) -> np.ndarray:
        """Absorbed fractions ``1 - rho_s - rho_d`` (N,)."""
        return np.maximum(0.0, 1.0 - self.specular - self.diffuse)

    @staticmethod
    def concatenate(*groups: Plates) -> Plates:
        """One ``Plates`` holding all plates of ``groups`` (e.g. a bus and its wings).

        The groups are valid Plates, so their union is: it is not validated again.
        """
        if not groups or not all(isinstance(g, Plates) for g in groups):
            raise ValueError("groups must be one or more Plates")
        return Plates._validated(
            np.concatenate([g.areas_m2 for g in groups]),
            np.concatenate([g.normals_b for g in groups]),
            np.concatenate([g.centers_b for g in groups]),
            np.concatenate([g.specular for g in groups]),
            np.concatenate([g.diffuse for g in groups]),
            np.concatenate([g.c_cross_n_m for g in groups]),
        )

    def with_normals(
        self, rows: Sequence[int] | np.ndarray, normals_b: Sequence[Sequence[float]] | np.ndarray
    ) -> Plates:
        """These plates with the normals of ``rows`` replaced by ``normals_b`` (len(rows), 3),
        unit vectors, body axes: e.g. turned wings (:func:`turn_wings`). Areas, centres and
        optics are shared and not validated again; only the new normals are checked.

        Bit for bit the ``Plates`` built from scratch with those normals.
        """
        n = len(self)
        idx = np.asarray(rows)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise ValueError(f"rows must be a 1-D sequence of plate indices, got {rows!r}")
        idx = idx.astype(np.intp)
        if idx.size and (idx.min() < 0 or idx.max() >= n or np.unique(idx).size != idx.size):
            raise ValueError(f"rows must be distinct plate indices in [0, {n}), got {rows!r}")
        new = np.asarray(normals_b, dtype=float)
        if new.shape != (idx.size, 3):
            raise ValueError(f"normals_b must have shape ({idx.size}, 3), got {new.shape}")
        norms = np.linalg.norm(new, axis=1)
        if not np.all(np.abs(norms - 1.0) <= _UNIT_TOL):
            raise ValueError(f"normals_b must be unit vectors, got norms {norms!r}")
        normals = self.normals_b.copy()
        normals[idx] = new
        return self._replace_normals(normals)

    def _replace_normals(self, normals: np.ndarray) -> Plates:
        """These plates with ``normals`` (N, 3), an owned array of valid unit normals: every
        other field is shared, only the torque arms ``c_n x n_n`` are recomputed."""
        normals = _frozen(normals)
        arms = np.empty_like(normals)
        plate_arms_kernel(self.centers_b, normals, arms)
        p = object.__new__(type(self))
        p.__dict__.update(self.__dict__)  # frozen: fill the fields without __setattr__
        object.__setattr__(p, "normals_b", normals)
        object.__setattr__(p, "c_cross_n_m", _frozen(arms))
        return p


def nplate_force_torque(
    plates: Plates, r_sc_sun_i: np.ndarray, R_i_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """N-plate SRP force ``F_i`` [N] (inertial) and torque ``T_b`` [N m] (body, about the CoM).

    ``r_sc_sun_i``: spacecraft from the Sun [m], inertial; ``R_i_b``: body-to-inertial rotation
    (``v_i = R_i_b v_b``). Per plate n (Montenbruck & Gill 2000, eq. 3.72-3.73), with
    ``s = r_sc_sun/|r_sc_sun|`` the direction the light travels and ``e = -s`` towards the Sun::

        cos(theta_n) = n_n . e                     (only lit plates, cos > 0, contribute)
        F_n = -P A_n cos(theta_n) [(1 - rho_s) e + 2 (rho_s cos(theta_n) + rho_d / 3) n_n]
            =  P A_n cos(theta_n) [(1 - rho_s) s - 2 (rho_s cos(theta_n) + rho_d / 3) n_n]

    The first term (absorbed plus the incoming momentum of the diffusely reflected photons)
    pushes along the light, away from the Sun; the second (the recoil of the specularly and the
    Lambertian diffusely reflected photons) pushes into the plate, along -n. ``P = H(d)/c``
    (eq:light-srp). Net force and torque: eq:srp-net-force, eq:srp-torque, eq:srp-net-torque,
    ``T = sum_n c_n x F_n`` in body axes.

    What changed against the paper's eq:srp-force, and why:

    * Reflection: eq:srp-force gives each plate ``P a_n (1 + r_n) cos(theta_n)`` along the light,
      i.e. the reflected photons leave straight back towards the Sun (a retro-reflector). A real
      surface reflects specularly (mirror direction) and diffusely (Lambertian about n); either
      way the reflected momentum adds along the normal, not along the light. The two agree only
      at normal incidence and for a purely absorbing plate; at 60 deg on a mirror the paper's
      force is along the light while the true one is along -n. So the paper's r_n is replaced by
      (rho_s, rho_d) and the standard flat-plate model above is used; the force now has a
      component across the light.
    * eq:srp-angle divides the position by its SQUARED norm, and eq:srp-force makes the force act
      along the un-normalised position vector (so it would scale with |r|). The unit vector ``s``
      is used here in both.
    * Only sunlit faces (``cos(theta_n) > 0``) contribute; the printed formula would let faces
      turned away from the Sun pull the spacecraft towards it.
    * The paper evaluates the angle and direction at each plate's centre of pressure; the rays
      are taken parallel here (the direction to plate and to CoM differ by ~l/r ~ 1e-11 rad).

    Evaluated without per-plate force vectors: with ``w_n = A_n (1 - rho_s) cos_n`` and
    ``u_n = cos_n (2 A_n rho_s cos_n + 2/3 A_n rho_d)`` (lit plates), ``F_b = P (sum w_n) s_b
    - P sum u_n n_n`` and ``T_b = P (sum w_n c_n) x s_b - P sum u_n (c_n x n_n)``, the
    ``c_n x n_n`` being precomputed by :class:`Plates`.

    The arithmetic is :func:`nplate_kernel` (compiled); this wrapper checks its inputs. Over a
    leading axis of (position, attitude) pairs: :func:`nplate_force_torque_batch`.
    """
    if not isinstance(plates, Plates):
        raise ValueError(f"plates must be a Plates instance, got {type(plates).__name__}")
    x, y, z, d = _sun_position(r_sc_sun_i)
    R = as_rotation(R_i_b)
    force_i = np.empty(3)
    torque_b = np.empty(3)
    status = nplate_kernel(
        np.array((x, y, z)),
        _srp_pressure_n_m2(d),
        R,
        plates.normals_b,
        plates.centers_b,
        plates.c_cross_n_m,
        plates.k_light_m2,
        plates.k_specular_m2,
        plates.k_diffuse_m2,
        force_i,
        torque_b,
    )
    if status:  # 2: r_sc_sun_i was checked above
        raise ValueError("R_i_b must be finite")
    return force_i, torque_b


def nplate_force_torque_batch(
    plates: Plates, r_sc_sun_i: np.ndarray, R_i_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`nplate_force_torque` over a leading axis (sigma points, Monte Carlo samples):
    ``r_sc_sun_i`` (N, 3) [m] and ``R_i_b`` (N, 3, 3), either of them may be a single (3,) /
    (3, 3) shared by all rows. Returns ``F_i`` (N, 3) [N] and ``T_b`` (N, 3) [N m]; each row is
    bit for bit what :func:`nplate_force_torque` gives it (:func:`nplate_batch_kernel`)."""
    if not isinstance(plates, Plates):
        raise ValueError(f"plates must be a Plates instance, got {type(plates).__name__}")
    r, R = position_rotation_pairs(r_sc_sun_i, R_i_b, "r_sc_sun_i")
    n = r.shape[0]
    # The pressure per row from its one implementation (sim.models.environment), at the
    # distance the single-pair wrapper uses.
    pressure = np.empty(n)
    for j, v in enumerate(r.tolist()):
        try:
            pressure[j] = _srp_pressure_n_m2(_sun_position(v)[3])
        except ValueError:
            raise ValueError(f"r_sc_sun_i must be finite and non-zero; row {j}: {v!r}") from None
    force_i = np.empty((n, 3))
    torque_b = np.empty((n, 3))
    status = np.empty(n, dtype=np.int64)
    nplate_batch_kernel(
        r,
        pressure,
        R,
        plates.normals_b,
        plates.centers_b,
        plates.c_cross_n_m,
        plates.k_light_m2,
        plates.k_specular_m2,
        plates.k_diffuse_m2,
        force_i,
        torque_b,
        status,
    )
    bad = np.flatnonzero(status)
    if bad.size:
        raise ValueError(f"R_i_b must be finite; rows {bad[:10].tolist()}")
    return force_i, torque_b


def cannonball_force_i(r_sc_sun_i: np.ndarray, area_m2: float, cr: float) -> np.ndarray:
    """Cannonball SRP force ``P(|r|) Cr A s`` [N], inertial, ``s`` the unit Sun -> spacecraft.

    Montenbruck & Gill 2000, eq. 3.75 (without the eclipse factor); the paper's low-fidelity SRP.
    ``cr`` is the radiation-pressure coefficient (physically 1 to 2; a flat plate facing the Sun
    has ``1 + rho_s + 2/3 rho_d`` in the N-plate model); any finite ``cr >= 0`` is accepted so that
    estimators can carry it as a state.
    """
    x, y, z, d = _sun_position(r_sc_sun_i)
    a = float(area_m2)
    if not (math.isfinite(a) and a > 0.0):
        raise ValueError(f"area_m2 must be finite and > 0 [m^2], got {area_m2!r}")
    c = float(cr)
    if not (math.isfinite(c) and c >= 0.0):
        raise ValueError(f"cr must be finite and >= 0, got {cr!r}")
    k = _srp_pressure_n_m2(d) * c * a / d
    return np.array([k * x, k * y, k * z])


@dataclass(frozen=True)
class CannonBall:
    """Cannonball SRP parameters: cross-section ``area_m2`` [m^2] and coefficient ``cr``."""

    area_m2: float
    cr: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.area_m2) and self.area_m2 > 0.0):
            raise ValueError(f"area_m2 must be finite and > 0 [m^2], got {self.area_m2!r}")
        if not (np.isfinite(self.cr) and self.cr >= 0.0):
            raise ValueError(f"cr must be finite and >= 0, got {self.cr!r}")

    def force_i(self, r_sc_sun_i: np.ndarray) -> np.ndarray:
        """SRP force [N], inertial (:func:`cannonball_force_i`)."""
        return cannonball_force_i(r_sc_sun_i, self.area_m2, self.cr)


# --- geometry builders ---------------------------------------------------------------------


def _dims(dims_m: Sequence[float] | np.ndarray, name: str = "dims_m") -> np.ndarray:
    d = np.asarray(dims_m, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise ValueError(f"{name} must be 3 finite lengths > 0 [m], got {dims_m!r}")
    return d


def _vec3(v: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers [m], got {v!r}")
    return a


def _optics(o: SurfaceOptics, name: str) -> SurfaceOptics:
    if not isinstance(o, SurfaceOptics):
        raise ValueError(f"{name} must be a SurfaceOptics, got {o!r}")
    return o


@dataclass(frozen=True, eq=False)
class Wing:
    """One flat two-sided solar wing for :func:`box_wing_plates`.

    ``area_m2`` [m^2] (one side); ``normal_b``: the front (cell side) normal, body axes (any
    finite non-zero 3-vector; stored normalised); ``center_b`` [m]: the wing's centre of pressure
    from the bus box's GEOMETRIC centre, body axes (not from the CoM: the builder shifts).
    """

    area_m2: float
    normal_b: np.ndarray
    center_b: np.ndarray

    def __post_init__(self) -> None:
        a = self.area_m2
        if isinstance(a, bool) or not isinstance(a, Real) or not (math.isfinite(a) and a > 0.0):
            raise ValueError(f"area_m2 must be finite and > 0 [m^2], got {a!r}")
        object.__setattr__(self, "area_m2", float(a))
        n = np.asarray(self.normal_b, dtype=float)
        nn = _norm(n) if n.shape == (3,) else 0.0
        if not (math.isfinite(nn) and nn > 0.0):
            raise ValueError(f"normal_b must be a finite non-zero 3-vector, got {self.normal_b!r}")
        object.__setattr__(self, "normal_b", _readonly(n / nn))
        object.__setattr__(self, "center_b", _readonly(_vec3(self.center_b, "center_b")))


_BOX_NORMALS_B = _frozen(
    np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
)


def cuboid_plates(
    dims_m: Sequence[float] | np.ndarray,
    optics: SurfaceOptics | Sequence[SurfaceOptics] = MLI_OPTICS,
    com_b: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> Plates:
    """The 6 faces of a box with edges ``dims_m`` (body x, y, z) [m].

    Faces in the order +x, -x, +y, -y, +z, -z. ``optics``: one :class:`SurfaceOptics` for every
    face or a sequence of 6 (same order); default :data:`MLI_OPTICS`. ``com_b`` [m]: the centre
    of mass measured from the box's geometric centre, body axes; the plate centres are returned
    from the CoM (face centre minus ``com_b``). Zero: a box centred on the CoM.
    """
    d = _dims(dims_m)
    com = _vec3(com_b, "com_b")
    if isinstance(optics, SurfaceOptics):
        faces = [optics] * 6
    else:
        faces = list(optics) if isinstance(optics, Sequence) else []
        if len(faces) != 6 or not all(isinstance(o, SurfaceOptics) for o in faces):
            raise ValueError(f"optics must be a SurfaceOptics or 6 of them, got {optics!r}")
    face_area = np.array([d[1] * d[2], d[0] * d[2], d[0] * d[1]])
    # Valid by construction (dims > 0, unit normals, finite centres, SurfaceOptics checked
    # their coefficients): not validated again.
    return Plates._validated(
        np.repeat(face_area, 2),
        _BOX_NORMALS_B,
        _BOX_NORMALS_B * (0.5 * d) - com,
        np.array([o.specular for o in faces]),
        np.array([o.diffuse for o in faces]),
    )


def box_wing_plates(
    bus_dims_m: Sequence[float] | np.ndarray,
    wings: Sequence[Wing],
    *,
    com_b: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    bus_optics: SurfaceOptics = MLI_OPTICS,
    wing_front_optics: SurfaceOptics = GAAS_CELL_OPTICS,
    wing_back_optics: SurfaceOptics = WING_BACK_OPTICS,
) -> Plates:
    """Box-wing model: the 6 bus faces plus, per wing, a front and a back plate.

    ``bus_dims_m``: bus box edges along body x, y, z [m]. ``wings``: a sequence of :class:`Wing`
    (own area, own front normal, own centre from the box's geometric centre); may be empty.
    ``com_b`` [m]: the centre of mass from the box's geometric centre, body axes; every plate
    centre is returned relative to the CoM. Optical coefficients: ``bus_optics`` (all six faces),
    ``wing_front_optics`` (cell side, normal ``+n``) and ``wing_back_optics`` (normal ``-n``).

    Plate order: +x, -x, +y, -y, +z, -z bus faces, then front, back of each wing in order.
    Fixed wings; for articulated wings turn them with :func:`turn_wings` when the wing angle
    changes. The bus does not shade the wings and the wings do not shade the bus (not modelled).
    """
    com = _vec3(com_b, "com_b")
    bus = cuboid_plates(bus_dims_m, _optics(bus_optics, "bus_optics"), com)
    front = _optics(wing_front_optics, "wing_front_optics")
    back = _optics(wing_back_optics, "wing_back_optics")
    if isinstance(wings, Wing) or not isinstance(wings, Sequence):
        raise ValueError(f"wings must be a sequence of Wing, got {wings!r}")
    if not wings:
        return bus
    if not all(isinstance(w, Wing) for w in wings):
        raise ValueError(f"wings must be a sequence of Wing, got {wings!r}")
    areas, normals, centers, spec, diff = [], [], [], [], []
    for w in wings:
        c = w.center_b - com
        areas += [w.area_m2, w.area_m2]
        normals += [w.normal_b, -w.normal_b]
        centers += [c, c]
        spec += [front.specular, back.specular]
        diff += [front.diffuse, back.diffuse]
    # Valid by construction (each Wing and SurfaceOptics checked itself): not validated again.
    return Plates.concatenate(
        bus,
        Plates._validated(
            np.array(areas), np.array(normals), np.array(centers), np.array(spec), np.array(diff)
        ),
    )


def turn_wings(plates: Plates, wing_normals_b: Sequence[Sequence[float]] | np.ndarray) -> Plates:
    """Plates of :func:`box_wing_plates` with the wings turned: wing k's front normal becomes
    ``wing_normals_b[k]`` (any finite non-zero 3-vector, normalised as :class:`Wing` does) and
    its back the opposite. Nothing else is rebuilt or validated again (cheap: for gimballed wings,
    whose plates change at every step of a slew).

    ``plates`` must come from :func:`box_wing_plates` (6 bus faces, then front and back of each
    wing), with ``len(wing_normals_b)`` wings. Bit for bit ``box_wing_plates`` of the same wings
    with those normals.
    """
    if not isinstance(plates, Plates):
        raise ValueError(f"plates must be a Plates instance, got {type(plates).__name__}")
    if len(plates) != 6 + 2 * len(wing_normals_b):
        raise ValueError(
            f"plates must be box_wing_plates of {len(wing_normals_b)} wings "
            f"({6 + 2 * len(wing_normals_b)} plates), got {len(plates)}"
        )
    normals = plates.normals_b.copy()
    for k, v in enumerate(wing_normals_b):
        n = np.asarray(v, dtype=float)
        nn = _norm(n) if n.shape == (3,) else 0.0
        if not (math.isfinite(nn) and nn > 0.0):
            raise ValueError(f"wing_normals_b[{k}] must be a finite non-zero 3-vector, got {v!r}")
        n = n / nn  # as Wing stores it
        normals[6 + 2 * k] = n
        normals[7 + 2 * k] = -n
    return plates._replace_normals(normals)


# --- compiled kernels ----------------------------------------------------------------------------
#
# One kernel per model (DESIGN.md, "Fast where it runs often"): unchecked, allocation-free,
# compiled with numba (cached on disk; no fastmath, so no reassociation or fused multiply-adds),
# called by the checking wrappers above and batched over a leading axis for filters.


@numba.njit(cache=True)
def nplate_kernel(
    r, pressure, R, normals, centers, arms, k_light, k_specular, k_diffuse, force_i, torque_b
):
    """N-plate SRP (the algorithm of :func:`nplate_force_torque`): force into ``force_i`` (3,)
    [N], inertial, and torque into ``torque_b`` (3,) [N m], body axes, about the CoM.

    ``r`` (3,) the spacecraft from the Sun [m], inertial; ``pressure`` [N/m^2] at ``|r|``
    (sim.models.environment.srp_pressure_n_m2); ``R`` (3, 3) body-to-inertial; per plate
    (N rows, the fields of :class:`Plates`): ``normals`` and ``centers`` (N, 3), ``arms``
    ``c_n x n_n`` (N, 3), ``k_light`` ``A (1 - rho_s)``, ``k_specular`` ``2 A rho_s``,
    ``k_diffuse`` ``2/3 A rho_d`` (N,). ``sum w_n`` is a compensated sum (Kahan-Babuska-
    Neumaier, with Knuth's TwoSum), in place of the wrapper's former ``math.fsum``.

    Returns 0, or (outputs then undefined) 1 if ``r`` is not finite or zero, 2 if ``R`` is not
    finite.
    """
    x, y, z = r[0], r[1], r[2]
    rr = x * x + y * y + z * z
    if not (math.isfinite(rr) and rr > 0.0):
        return 1
    d = math.sqrt(rr)
    s0, s1, s2 = x / d, y / d, z / d  # the light's direction, inertial
    b0 = R[0, 0] * s0 + R[1, 0] * s1 + R[2, 0] * s2  # ... and in body axes, R^T s
    b1 = R[0, 1] * s0 + R[1, 1] * s1 + R[2, 1] * s2
    b2 = R[0, 2] * s0 + R[1, 2] * s1 + R[2, 2] * s2
    if not math.isfinite(b0 * b0 + b1 * b1 + b2 * b2):
        return 2
    wsum = wcomp = 0.0  # sum w_n, compensated: wsum + wcomp
    f0 = f1 = f2 = 0.0  # sum u_n n_n
    c0 = c1 = c2 = 0.0  # sum w_n c_n
    t0 = t1 = t2 = 0.0  # sum u_n (c_n x n_n)
    for k in range(normals.shape[0]):
        n0, n1, n2 = normals[k, 0], normals[k, 1], normals[k, 2]
        cos = -(n0 * b0 + n1 * b1 + n2 * b2)  # n . e, e towards the Sun
        if cos < 0.0:  # lit faces only
            cos = 0.0
        w = k_light[k] * cos  # along the light [m^2]
        u = cos * (k_specular[k] * cos + k_diffuse[k])  # along -n [m^2]
        wsum, err = two_sum(wsum, w)
        wcomp += err
        f0 += u * n0
        f1 += u * n1
        f2 += u * n2
        c0 += w * centers[k, 0]
        c1 += w * centers[k, 1]
        c2 += w * centers[k, 2]
        t0 += u * arms[k, 0]
        t1 += u * arms[k, 1]
        t2 += u * arms[k, 2]
    a = pressure * (wsum + wcomp)
    force_i[0] = a * s0 - pressure * (R[0, 0] * f0 + R[0, 1] * f1 + R[0, 2] * f2)
    force_i[1] = a * s1 - pressure * (R[1, 0] * f0 + R[1, 1] * f1 + R[1, 2] * f2)
    force_i[2] = a * s2 - pressure * (R[2, 0] * f0 + R[2, 1] * f1 + R[2, 2] * f2)
    torque_b[0] = pressure * (c1 * b2 - c2 * b1 - t0)
    torque_b[1] = pressure * (c2 * b0 - c0 * b2 - t1)
    torque_b[2] = pressure * (c0 * b1 - c1 * b0 - t2)
    return 0


@numba.njit(cache=True)
def nplate_batch_kernel(
    r,
    pressure,
    R,
    normals,
    centers,
    arms,
    k_light,
    k_specular,
    k_diffuse,
    force_i,
    torque_b,
    status,
):
    """:func:`nplate_kernel` over a leading axis: ``r`` (M, 3), ``pressure`` (M,), ``R``
    (M, 3, 3), ``force_i`` and ``torque_b`` (M, 3); ``status`` (M,) int out (0 for a good row)."""
    for j in range(r.shape[0]):
        status[j] = nplate_kernel(
            r[j],
            pressure[j],
            R[j],
            normals,
            centers,
            arms,
            k_light,
            k_specular,
            k_diffuse,
            force_i[j],
            torque_b[j],
        )


@numba.njit(cache=True)
def plate_arms_kernel(centers, normals, out):
    """Torque arms ``c_n x n_n`` (N, 3) of plates into ``out`` (the same arithmetic as
    ``np.cross``: ``a1 b2 - a2 b1``, ...)."""
    for k in range(centers.shape[0]):
        a0, a1, a2 = centers[k, 0], centers[k, 1], centers[k, 2]
        n0, n1, n2 = normals[k, 0], normals[k, 1], normals[k, 2]
        out[k, 0] = a1 * n2 - a2 * n1
        out[k, 1] = a2 * n0 - a0 * n2
        out[k, 2] = a0 * n1 - a1 * n0

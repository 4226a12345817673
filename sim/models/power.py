"""Power subsystem models (paper sec:power): solar arrays, bus, battery; low and high fidelity.

Pure functions and frozen parameter dataclasses; no state, no randomness.

Conventions
-----------
* SI inside; energies handed between steps are in Wh where the paper uses Wh (``e_net_wh``).
* Battery current sign: **positive current charges the battery** (flows into it), negative
  current discharges it. Battery power ``p_batt_w`` follows the same sign (into the battery > 0).
* Sun direction: ``r_sc_sun_i`` is the spacecraft position relative to the Sun (inertial); the
  unit vector from the spacecraft (array) to the Sun is therefore ``-r_sc_sun_i / |r_sc_sun_i|``.
  ``u_sun_b`` is that unit vector in body components.

Fidelities
----------
Low fidelity (LF): eq:power-solar-angle-lf, eq:power-solar-lf, eq:power-net-lf,
eq:power-net-energy-lf, eq:power-charge-lf.
High fidelity (HF): single-diode I-V model of each array for eq:power-solar-voltage-mf /
eq:power-solar-voltage-hf, MPPT eq:power-solar-mppt, bus converter loss (mu of eq:power-net-hf),
Coulomb counting eq:power-charge-hf with coulombic efficiency, and an OCV + R0 + one RC pair
(first-order Thevenin) battery.

Constant defined here (not in sim.models.constants): ``ELEMENTARY_CHARGE_C`` (SI, exact).

Compiled kernels
----------------
The arithmetic of the models that run every power step (cell constants and MPP of the HF
arrays, LF array power, converter, battery OCV / polarisation / current for power / SoC step /
fade, and the whole bus and battery step of the truth) is in numba kernels at the bottom of this
module (DESIGN.md, "Fast where it runs often"): unchecked, allocation-free, ``cache=True``, no
fastmath. The public functions are thin wrappers that check their arguments and call the same
kernels, so filters, sensors and the truth share one implementation. The parameter dataclasses
pack their figures once, at construction, into small float arrays for the kernels (layouts
``CELL_*``, ``BATT_*``, ``CONV_*`` below). All kernels live in this one file on purpose: numba's
on-disk cache is invalidated only by a change of the file that defines a cached function, not of
the files it calls into.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import wrightomega

from sim.models import portable
from sim.models.constants import (
    BOLTZMANN_J_K,
    JULIAN_YEAR_S,
    SOLAR_IRRADIANCE_1AU_W_M2,
)
from sim.models.environment import solar_irradiance_w_m2

#: Elementary charge [C]. SI definition (exact, 2019 redefinition).
ELEMENTARY_CHARGE_C: float = 1.602176634e-19

#: Celsius offset [K].
_ZERO_C_K: float = 273.15

_UNIT_TOL = 1e-6

# --- kernel parameter layouts (columns of the packed float arrays) ---------------------------
#: ``SolarArrayHF._cell`` (one row per array in a stack, see :func:`pack_cells`).
(
    CELL_N_SERIES,
    CELL_N_PARALLEL,
    CELL_ISC_REF_A,
    CELL_VOC_REF_V,
    CELL_IDEALITY,
    CELL_RS_OHM,
    CELL_RSH_OHM,
    CELL_DISC_DT_A_K,
    CELL_DVOC_DT_V_K,
    CELL_T_REF_K,
    CELL_G_REF_W_M2,
    CELL_DEGRADATION_PER_YEAR,
    CELL_ETA,
) = range(13)
CELL_N_PARAMS = 13
#: ``BatteryParams._kpar``; the OCV table is in ``_ksoc`` / ``_kocv`` (and ``_kcum``, the
#: cumulative OCV integral at the nodes).
(
    BATT_CAPACITY_WH,
    BATT_ETA_CHARGE,
    BATT_ETA_DISCHARGE,
    BATT_N_SERIES,
    BATT_R0_OHM,
    BATT_R1_OHM,
    BATT_TAU1_S,
    BATT_COULOMBIC_EFFICIENCY,
    BATT_FADE_PER_YEAR,
    BATT_FADE_PER_EFC,
    BATT_I_MAX_CHARGE_A,
    BATT_I_MAX_DISCHARGE_A,
    BATT_NOMINAL_VOLTAGE_V,
    BATT_CAPACITY_AH,
) = range(14)
#: ``ConverterParams._kpar``.
CONV_P_FIXED_LOSS_W, CONV_K_PROPORTIONAL, CONV_K_CONDUCTION_PER_W = range(3)

# --- kernel status codes (0 = done; the wrappers turn the others into ValueError) -------------
STATUS_OK = 0
STATUS_BAD_INPUT = 1  # an argument outside its domain (NaN, negative, SoC outside [0, 1], ...)
STATUS_CELL_TEMPERATURE = 2  # temperature outside the linear cell model (Isc or Voc <= 0)
STATUS_CELL_NO_DIODE = 3  # cell parameters give I0 <= 0
STATUS_MPP_NO_CONVERGENCE = 4  # Newton on the MPP did not converge (wrappers fall back to mppt)
STATUS_NO_SOURCE_VOLTAGE = 5  # OCV + phi v1 <= 0
STATUS_OVER_MAX_POWER = 6  # discharge demand beyond E^2/(4R) with clip=False


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _finite(name: str, x: float) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return x


def _in_range(name: str, x: float, lo: float, hi: float) -> float:
    x = _finite(name, x)
    if not lo <= x <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {x!r}")
    return x


def _positive(name: str, x: float) -> float:
    x = _finite(name, x)
    if not x > 0.0:
        raise ValueError(f"{name} must be > 0, got {x!r}")
    return x


def _non_negative(name: str, x: float) -> float:
    x = _finite(name, x)
    if not x >= 0.0:
        raise ValueError(f"{name} must be >= 0, got {x!r}")
    return x


def _unit3(name: str, v: Sequence[float]) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {v!r}")
    if abs(portable.norm(a.ravel()) - 1.0) > _UNIT_TOL:
        raise ValueError(f"{name} must be a unit vector (|n| = 1 within {_UNIT_TOL}), got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def solar_irradiance_w_m2_at(distance_m: float) -> float:
    """Solar irradiance H(d) [W/m^2] at ``distance_m`` from the Sun (eq:light-irradiance).

    The one implementation is :func:`sim.models.environment.solar_irradiance_w_m2`; this name
    checks the argument under this module's field name and calls it.
    """
    return solar_irradiance_w_m2(_positive("distance_m", distance_m))


# --------------------------------------------------------------------------------------------
# 1. Solar array, low fidelity
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SolarArray:
    """One flat solar array for the LF model (eq:power-solar-lf).

    ``area_m2`` a_j, ``efficiency`` e_j (cell efficiency), ``packing_fraction`` p_j, and the
    outward unit normal ``normal_b`` (body components; for a gimballed wing, the normal at gimbal
    angle 0). ``gimbal_axis_b`` is None for a body-mounted array, else the unit rotation axis.
    """

    name: str
    area_m2: float
    efficiency: float
    packing_fraction: float
    normal_b: tuple[float, float, float]
    gimbal_axis_b: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        _positive("area_m2", self.area_m2)
        _in_range("efficiency", self.efficiency, 0.0, 1.0)
        _in_range("packing_fraction", self.packing_fraction, 0.0, 1.0)
        object.__setattr__(self, "normal_b", _unit3("normal_b", self.normal_b))
        if self.gimbal_axis_b is not None:
            object.__setattr__(self, "gimbal_axis_b", _unit3("gimbal_axis_b", self.gimbal_axis_b))


@dataclass(frozen=True, eq=False)
class SolarArrays:
    """J solar arrays stacked for vectorised LF evaluation (read-only numpy arrays).

    ``areas_m2 (J,)``, ``efficiency (J,)``, ``packing (J,)``, ``normals_b (J,3)`` (gimbal angle 0),
    ``gimbal_axes_b (J,3)`` (zero rows for fixed arrays), ``gimballed (J,) bool``; ``aep_m2`` is
    the precomputed product a_j e_j p_j. Build with :meth:`from_arrays`.
    """

    names: tuple[str, ...]
    areas_m2: np.ndarray
    efficiency: np.ndarray
    packing: np.ndarray
    normals_b: np.ndarray
    gimbal_axes_b: np.ndarray
    gimballed: np.ndarray
    aep_m2: np.ndarray = field(init=False, repr=False)
    _rod: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False, repr=False)
    _geom: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.names)
        if n == 0:
            raise ValueError("names must hold at least one array")
        areas = np.array(self.areas_m2, dtype=float)
        eff = np.array(self.efficiency, dtype=float)
        pack = np.array(self.packing, dtype=float)
        normals = np.array(self.normals_b, dtype=float)
        axes = np.array(self.gimbal_axes_b, dtype=float)
        gimb = np.array(self.gimballed, dtype=bool)
        for fname, arr, shape in (
            ("areas_m2", areas, (n,)),
            ("efficiency", eff, (n,)),
            ("packing", pack, (n,)),
            ("normals_b", normals, (n, 3)),
            ("gimbal_axes_b", axes, (n, 3)),
            ("gimballed", gimb, (n,)),
        ):
            if arr.shape != shape:
                raise ValueError(f"{fname} must have shape {shape}, got {arr.shape}")
            if arr.dtype != bool and not np.all(np.isfinite(arr)):
                raise ValueError(f"{fname} must be finite")
        if np.any(areas <= 0.0):
            raise ValueError("areas_m2 must be > 0")
        if np.any((eff < 0.0) | (eff > 1.0)):
            raise ValueError("efficiency must be in [0, 1]")
        if np.any((pack < 0.0) | (pack > 1.0)):
            raise ValueError("packing must be in [0, 1]")
        if np.any(np.abs(np.linalg.norm(normals, axis=1) - 1.0) > _UNIT_TOL):
            raise ValueError("normals_b rows must be unit vectors")
        if np.any(np.abs(np.linalg.norm(axes[gimb], axis=1) - 1.0) > _UNIT_TOL):
            raise ValueError("gimbal_axes_b rows of gimballed arrays must be unit vectors")
        for fname, arr in (
            ("areas_m2", areas),
            ("efficiency", eff),
            ("packing", pack),
            ("normals_b", normals),
            ("gimbal_axes_b", axes),
            ("gimballed", gimb),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, fname, arr)
        aep = areas * eff * pack
        aep.setflags(write=False)
        object.__setattr__(self, "aep_m2", aep)
        # Rodrigues' formula split into constant parts, n(angle) = c A + s B + C with
        # A = n - k (k.n), B = k x n, C = k (k.n); fixed arrays: A = B = 0, C = n.
        g = gimb[:, None]
        k = np.where(g, axes, 0.0)
        kkn = k * np.sum(k * normals, axis=1)[:, None]
        rod = (np.where(g, normals - kkn, 0.0), np.cross(k, normals), np.where(g, kkn, normals))
        for part in rod:
            part.setflags(write=False)
        object.__setattr__(self, "_rod", rod)
        # The same, stacked for the kernels: (4, J, 3) = normals at angle 0, A, B, C.
        object.__setattr__(self, "_geom", _readonly(np.stack([normals, *rod])))
        object.__setattr__(self, "names", tuple(self.names))

    @classmethod
    def from_arrays(cls, arrays: Sequence[SolarArray]) -> SolarArrays:
        """Stack a sequence of :class:`SolarArray`."""
        zero = (0.0, 0.0, 0.0)
        return cls(
            names=tuple(a.name for a in arrays),
            areas_m2=np.array([a.area_m2 for a in arrays]),
            efficiency=np.array([a.efficiency for a in arrays]),
            packing=np.array([a.packing_fraction for a in arrays]),
            normals_b=np.array([a.normal_b for a in arrays]).reshape(-1, 3),
            gimbal_axes_b=np.array([a.gimbal_axis_b or zero for a in arrays]).reshape(-1, 3),
            gimballed=np.array([a.gimbal_axis_b is not None for a in arrays], dtype=bool),
        )

    def __len__(self) -> int:
        return len(self.names)

    def normals_at(self, gimbal_angle_rad: float) -> np.ndarray:
        """(J,3) normals with every gimballed array turned by ``gimbal_angle_rad`` (one shaft).

        Same as :func:`wing_normal_b` row by row, with its constant parts precomputed
        (``cos(angle) A + sin(angle) B + C``, :func:`normals_at_kernel`).
        """
        if gimbal_angle_rad == 0.0:
            return self.normals_b
        out = np.empty((len(self.names), 3))
        normals_at_kernel(float(gimbal_angle_rad), self._geom, out)
        return out


def wing_normal_b(base_normal_b: np.ndarray, axis_b: np.ndarray, angle_rad: float) -> np.ndarray:
    """Normal of a gimballed wing: ``base_normal_b`` turned by ``angle_rad`` about unit ``axis_b``.

    Rodrigues' formula, ``n' = n c + (k x n) s + k (k . n)(1 - c)`` (right-hand rule about k).
    Plain numpy (no scipy Rotation object) because it runs every step.
    """
    n = np.asarray(base_normal_b, dtype=float)
    k = np.asarray(axis_b, dtype=float)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return n * c + np.cross(k, n) * s + k * (portable.dot(k, n) * (1.0 - c))


#: Gimbal (shaft) axis of both wings, body components: the wings extend along +/- y.
WING_AXIS_B: tuple[float, float, float] = (0.0, 1.0, 0.0)
#: Cant of each wing about body z [rad]. A design choice of this toolkit (not in the paper): it
#: gives the two wings distinct normals, so the five arrays have five different normals (DESIGN,
#: "Fusion and awareness"). With the cant, y-components of the wing normals are +/- sin(10 deg).
WING_CANT_RAD: float = math.radians(10.0)


def default_solar_array_list(
    efficiency: float = 0.28, packing_fraction: float = 0.74
) -> tuple[SolarArray, ...]:
    """The default five arrays: three small body-mounted arrays and two large gimballed wings.

    Efficiency 0.28 and packing 0.74 from REFERENCE-PARAMETERS (MuSCAT DART file); the areas
    (0.25 / 0.15 / 0.15 m^2 body arrays, 2.0 m^2 per wing) are this toolkit's assumption for a
    178 kg SEP spacecraft (about 1.1 kW from the wings at 1 au).
    """
    cw, sw = math.cos(WING_CANT_RAD), math.sin(WING_CANT_RAD)
    e, p = efficiency, packing_fraction
    return (
        SolarArray("body_+x", 0.25, e, p, (1.0, 0.0, 0.0)),
        SolarArray("body_+y", 0.15, e, p, (0.0, 1.0, 0.0)),
        SolarArray("body_+z", 0.15, e, p, (0.0, 0.0, 1.0)),
        SolarArray("wing_+y", 2.0, e, p, (cw, sw, 0.0), WING_AXIS_B),
        SolarArray("wing_-y", 2.0, e, p, (cw, -sw, 0.0), WING_AXIS_B),
    )


def default_solar_arrays() -> SolarArrays:
    """:func:`default_solar_array_list` stacked as :class:`SolarArrays`."""
    return SolarArrays.from_arrays(default_solar_array_list())


def _as_arrays(arrays: SolarArrays | SolarArray | Sequence[SolarArray]) -> SolarArrays:
    if isinstance(arrays, SolarArrays):
        return arrays
    if isinstance(arrays, SolarArray):
        return SolarArrays.from_arrays([arrays])
    return SolarArrays.from_arrays(list(arrays))  # slow path: pass SolarArrays in loops


def sun_unit_b(r_sc_sun_i: np.ndarray, R_i_b: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit vector from the spacecraft to the Sun in body axes, and the Sun distance [m]."""
    r = np.asarray(r_sc_sun_i, dtype=float)
    d = portable.norm(r)
    if not math.isfinite(d) or d == 0.0:
        raise ValueError(f"r_sc_sun_i must be finite and non-zero, got {r_sc_sun_i!r}")
    return portable.matTvec(np.asarray(R_i_b, dtype=float), -r / d), d


def incidence_cos(r_sc_sun_i: np.ndarray, R_i_b: np.ndarray, normal_b: np.ndarray) -> float:
    """cos(theta_j) of eq:power-solar-angle-lf, clipped to 0 for a back-lit array.

    Deviation from the printed equation: it divides the position by its *squared* norm and dots
    the spacecraft-from-Sun vector itself with the normal, which is neither a unit vector nor
    pointing to the Sun (it would give cos < 0 for a lit array). Implemented is the physics: the
    unit vector from the array to the Sun, ``-r_sc_sun_i/|r_sc_sun_i|``, dotted with the
    inertial normal ``R_i_b n_b``. The array's offset from the centre of mass is neglected
    (a few metres against ~1e11 m: relative error < 1e-10 in the angle).
    """
    r = np.asarray(r_sc_sun_i, dtype=float)
    d = portable.norm(r)
    if not math.isfinite(d) or d == 0.0:
        raise ValueError(f"r_sc_sun_i must be finite and non-zero, got {r_sc_sun_i!r}")
    n_i = portable.matvec(np.asarray(R_i_b, dtype=float), np.asarray(normal_b, dtype=float))
    c = -portable.dot(r, n_i) / d
    return c if c > 0.0 else 0.0


def _check_u(u_sun_b: np.ndarray) -> np.ndarray:
    u = np.asarray(u_sun_b, dtype=float)
    if u.shape != (3,):
        raise ValueError(f"u_sun_b must be a 3-vector, got shape {u.shape}")
    nn = portable.dot(u, u)
    if not abs(nn - 1.0) <= 2e-6:  # also rejects NaN
        raise ValueError(f"u_sun_b must be a unit vector, got |u|^2 = {nn!r}")
    return u


def array_power_lf_w(
    arrays_or_params: SolarArrays | Sequence[SolarArray],
    u_sun_b: np.ndarray,
    irradiance_w_m2: float,
    normals_b: np.ndarray | None = None,
    efficiency: np.ndarray | None = None,
) -> np.ndarray:
    """Per-array LF powers [W], ``H a_j e_j p_j max(0, n_j . u_sun_b)`` (eq:power-solar-lf).

    ``u_sun_b``: unit vector to the Sun, body axes. ``normals_b`` (J,3) overrides the stored
    normals (e.g. ``arrays.normals_at(gimbal_angle)``); ``efficiency`` (J,) overrides e_j (a
    degraded or estimated panel health). Pass :class:`SolarArrays` in loops (a list is stacked
    on every call).
    """
    arrays = _as_arrays(arrays_or_params)
    u = np.ascontiguousarray(_check_u(u_sun_b))
    h = _non_negative("irradiance_w_m2", irradiance_w_m2)
    n = arrays.normals_b if normals_b is None else np.ascontiguousarray(normals_b, dtype=float)
    aep = arrays.aep_m2
    if n.shape != (aep.shape[0], 3):
        raise ValueError(f"normals_b must have shape {(aep.shape[0], 3)}, got {n.shape}")
    if efficiency is not None:
        eff = np.asarray(efficiency, dtype=float)
        if eff.shape != aep.shape or np.any((eff < 0.0) | (eff > 1.0)) or np.any(np.isnan(eff)):
            raise ValueError(f"efficiency must have shape {aep.shape} with values in [0, 1]")
        aep = arrays.areas_m2 * arrays.packing * eff
    out = np.empty(aep.shape[0])
    array_power_lf_kernel(h, np.ascontiguousarray(aep), n, u, out)
    return out


def array_power_lf_jac_u_b(
    arrays: SolarArrays,
    u_sun_b: np.ndarray,
    irradiance_w_m2: float,
    normals_b: np.ndarray | None = None,
) -> np.ndarray:
    """(J,3) Jacobian d P_j / d u_sun_b of :func:`array_power_lf_w` (zero rows when back-lit).

    For a factor graph: the LF array powers as a function of the Sun direction.
    """
    u = _check_u(u_sun_b)
    h = _non_negative("irradiance_w_m2", irradiance_w_m2)
    n = arrays.normals_b if normals_b is None else np.asarray(normals_b, dtype=float)
    lit = portable.matvec(n, u) > 0.0
    return (h * arrays.aep_m2 * lit)[:, None] * n


def solar_power_lf_w(
    arrays: SolarArrays | Sequence[SolarArray],
    r_sc_sun_i: np.ndarray,
    R_i_b: np.ndarray,
    gimbal_angle_rad: float = 0.0,
) -> float:
    """Total LF solar power [W] of all arrays (eq:power-solar-lf with eq:light-irradiance).

    ``H(d)`` of eq:light-irradiance at ``d = |r_sc_sun_i|``; no occlusion, no degradation (that
    is what makes it low fidelity).
    """
    arrs = _as_arrays(arrays)
    u_b, d = sun_unit_b(r_sc_sun_i, R_i_b)
    h = solar_irradiance_w_m2(d)
    return float(np.sum(array_power_lf_w(arrs, u_b, h, arrs.normals_at(gimbal_angle_rad))))


# --------------------------------------------------------------------------------------------
# 2. Solar array, high fidelity: single-diode model
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SolarArrayHF:
    """An array of identical cells, ``n_series`` in a string, ``n_parallel`` strings.

    Single-diode (five-parameter) cell model, ``I = Iph - I0 (exp((V + I Rs)/a) - 1) -
    (V + I Rs)/Rsh`` with ``a = n k T / q`` (Villalva, Gazoli & Filho 2009, IEEE Trans. Power
    Electron. 24(5):1198). Reference cell data: Azur Space 3G30C-Advanced datasheet (GaInP/GaAs/Ge
    triple junction, 30.18 cm^2, BOL, 28 C, AM0 1367 W/m^2): Isc 0.520 A, Voc 2.700 V, Vmp 2.411 V,
    Imp 0.504 A; dVoc/dT -6.2 mV/K, dIsc/dT +0.36 mA/K (BOL; secondary sources quote -6.0 to
    -6.5 mV/K and +0.32 to +0.36 mA/K). Note the datasheet reference is 1367 W/m^2, not 1360.8.

    ``ideality`` 2.458 and ``rs_ohm`` 0.1129 were fitted (fsolve, with ``rsh_ohm`` fixed at
    1000 ohm) so that the model's MPP reproduces the datasheet Vmp/Imp (test_power pins this).
    Cell MPP efficiency 2.411*0.504/(1367*30.18e-4) = 0.2945.

    ``degradation_per_year`` L_d: remaining power fraction ``(1 - L_d)^years`` (SMAD, Wertz &
    Larson 1999, sec. 11.4); 0.5 %/yr is within the 0.44-1.03 %/yr observed for GaAs arrays in
    GEO (Lohmeyer et al. 2018, IJSPACESE 5(1)). ``eta`` is the design/assembly factor (mismatch,
    wiring), applied to the photo-current. Temperature coefficients are linear about ``t_ref_k``.

    ``packing_fraction`` is derived: ``n_series n_parallel cell_area / area_m2``.
    """

    name: str
    area_m2: float
    normal_b: tuple[float, float, float]
    n_series: int
    n_parallel: int
    cell_area_m2: float = 30.18e-4
    isc_ref_a: float = 0.520
    voc_ref_v: float = 2.700
    vmp_ref_v: float = 2.411
    imp_ref_a: float = 0.504
    ideality: float = 2.458
    rs_ohm: float = 0.1129
    rsh_ohm: float = 1000.0
    disc_dt_a_k: float = 0.36e-3
    dvoc_dt_v_k: float = -6.2e-3
    t_ref_k: float = 28.0 + _ZERO_C_K
    g_ref_w_m2: float = 1367.0
    degradation_per_year: float = 0.005
    eta: float = 0.97
    gimbal_axis_b: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        _positive("area_m2", self.area_m2)
        object.__setattr__(self, "normal_b", _unit3("normal_b", self.normal_b))
        if self.gimbal_axis_b is not None:
            object.__setattr__(self, "gimbal_axis_b", _unit3("gimbal_axis_b", self.gimbal_axis_b))
        for fname in ("n_series", "n_parallel"):
            v = getattr(self, fname)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{fname} must be an integer >= 1, got {v!r}")
        for fname in (
            "cell_area_m2",
            "isc_ref_a",
            "voc_ref_v",
            "vmp_ref_v",
            "imp_ref_a",
            "ideality",
            "rs_ohm",
            "rsh_ohm",
            "t_ref_k",
            "g_ref_w_m2",
        ):
            _positive(fname, getattr(self, fname))
        if not (self.vmp_ref_v < self.voc_ref_v and self.imp_ref_a < self.isc_ref_a):
            raise ValueError("vmp_ref_v < voc_ref_v and imp_ref_a < isc_ref_a are required")
        _finite("disc_dt_a_k", self.disc_dt_a_k)
        _finite("dvoc_dt_v_k", self.dvoc_dt_v_k)
        _in_range("degradation_per_year", self.degradation_per_year, 0.0, 0.999)
        _in_range("eta", self.eta, 0.0, 1.0)
        if self.n_series * self.n_parallel * self.cell_area_m2 > self.area_m2 * (1 + 1e-12):
            raise ValueError(
                "area_m2 is smaller than n_series*n_parallel*cell_area_m2 (packing_fraction > 1)"
            )
        eff = self.vmp_ref_v * self.imp_ref_a / (self.g_ref_w_m2 * self.cell_area_m2)
        if eff >= 1.0:
            raise ValueError(f"datasheet values give a cell efficiency {eff} >= 1")
        # Packed once for the kernels (layout CELL_*); an attribute, not a field, so it takes
        # no part in eq, hash, repr or dataclasses.asdict.
        cell = np.empty(CELL_N_PARAMS)
        cell[CELL_N_SERIES] = self.n_series
        cell[CELL_N_PARALLEL] = self.n_parallel
        cell[CELL_ISC_REF_A] = self.isc_ref_a
        cell[CELL_VOC_REF_V] = self.voc_ref_v
        cell[CELL_IDEALITY] = self.ideality
        cell[CELL_RS_OHM] = self.rs_ohm
        cell[CELL_RSH_OHM] = self.rsh_ohm
        cell[CELL_DISC_DT_A_K] = self.disc_dt_a_k
        cell[CELL_DVOC_DT_V_K] = self.dvoc_dt_v_k
        cell[CELL_T_REF_K] = self.t_ref_k
        cell[CELL_G_REF_W_M2] = self.g_ref_w_m2
        cell[CELL_DEGRADATION_PER_YEAR] = self.degradation_per_year
        cell[CELL_ETA] = self.eta
        object.__setattr__(self, "_cell", _readonly(cell))

    @property
    def packing_fraction(self) -> float:
        """Cell area over array area."""
        return self.n_series * self.n_parallel * self.cell_area_m2 / self.area_m2

    @property
    def cell_mpp_efficiency_ref(self) -> float:
        """Datasheet MPP efficiency of one cell, ``Vmp Imp / (G_ref A_cell)``."""
        return self.vmp_ref_v * self.imp_ref_a / (self.g_ref_w_m2 * self.cell_area_m2)

    def equivalent_lf(self) -> SolarArray:
        """LF array with e_j = eta * datasheet cell MPP efficiency, same area and packing.

        At reference temperature, unshaded, undegraded and at the MPP the HF power equals this
        array's LF power up to the single-diode fit and the nonlinearity of Pmp in the light
        level (irradiance other than 1367 W/m^2, eta < 1): < 0.5 % (tested at 1 %).
        """
        return SolarArray(
            self.name,
            self.area_m2,
            self.eta * self.cell_mpp_efficiency_ref,
            self.packing_fraction,
            self.normal_b,
            self.gimbal_axis_b,
        )

    @classmethod
    def from_lf(cls, lf: SolarArray, n_series: int, **cell: float) -> SolarArrayHF:
        """HF array on the LF array's area, as many strings of ``n_series`` cells as fit in
        ``area * packing`` (at least one); the LF efficiency is replaced by the cell model's."""
        cell_area = float(cell.get("cell_area_m2", cls.cell_area_m2))
        n_par = max(1, int(lf.area_m2 * lf.packing_fraction / (n_series * cell_area)))
        return cls(
            lf.name,
            lf.area_m2,
            lf.normal_b,
            n_series,
            n_par,
            gimbal_axis_b=lf.gimbal_axis_b,
            **cell,
        )


def _cell_constants(
    params: SolarArrayHF,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float,
    age_s: float,
) -> tuple[float, float, float]:
    """Cell photo-current Iph [A], saturation current I0 [A] and modified ideality a [V].

    I0(T) and the 1-sun photo-current are chosen so that the curve passes exactly through
    (0, Isc(T)) and (Voc(T), 0) at G_ref, with the linear datasheet coefficients (Villalva et al.
    2009, sec. III, extended with Rs and Rsh in closed form). The photo-current then scales with
    ``G cos(theta) / G_ref (1 - O) (1 - L_d)^years eta`` (uniform shading: no string mismatch and
    no bypass diodes are modelled). ``cos_theta`` in [-1, 1]; a back-lit array (cos < 0) gets
    no photo-current.
    """
    args = _cell_args(irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    iph, i0, a, status = cell_constants_kernel(params._cell, *args)
    _raise_cell_status(status, args[2])
    return iph, i0, a


def _cell_args(
    irradiance_w_m2: float, cos_theta: float, temperature_k: float, shading: float, age_s: float
) -> tuple[float, float, float, float, float]:
    return (
        _non_negative("irradiance_w_m2", irradiance_w_m2),
        _in_range("cos_theta", cos_theta, -1.0, 1.0),
        _positive("temperature_k", temperature_k),
        _in_range("shading", shading, 0.0, 1.0),
        _non_negative("age_s", age_s),
    )


def _raise_cell_status(status: int, t: float) -> None:
    if status == STATUS_CELL_TEMPERATURE:
        raise ValueError(f"temperature_k = {t} is outside the linear cell model (Isc or Voc <= 0)")
    if status == STATUS_CELL_NO_DIODE:
        raise ValueError(f"temperature_k = {t}: cell parameters give no valid diode (I0 <= 0)")
    if status not in (STATUS_OK, STATUS_MPP_NO_CONVERGENCE):
        raise ValueError(f"cell model: invalid arguments (kernel status {status})")


def _cell_voltage(
    i_cell: float | np.ndarray, iph: float, i0: float, a: float, rs: float, rsh: float
):
    """Cell voltage for cell current (Lambert W form, Jain & Kapoor 2004, Sol. Energy Mater.
    Sol. Cells 81:269). ``W(x e^x-form)`` is evaluated as Wright omega ``W(e^z) = omega(z)``
    (scipy.special.wrightomega) because the argument ``e^{Rsh Iph / a}`` overflows a double."""
    il = iph + i0
    z = math.log(i0 * rsh / a) + rsh * (il - i_cell) / a
    return (il - i_cell) * rsh - i_cell * rs - a * wrightomega(z)


def _cell_current(
    v_cell: float | np.ndarray, iph: float, i0: float, a: float, rs: float, rsh: float
):
    """Cell current for cell voltage (explicit Lambert W form, Jain & Kapoor 2004)."""
    il = iph + i0
    s = rs + rsh
    z = math.log(rs * i0 * rsh / (a * s)) + rsh * (rs * il + v_cell) / (a * s)
    return (rsh * il - v_cell) / s - (a / rs) * wrightomega(z)


def array_voltage_v(
    params: SolarArrayHF,
    i_load_a: float,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
) -> float:
    """Array output voltage [V] at load current ``i_load_a`` (eq:power-solar-voltage-hf).

    Closed form: the single-diode equation solved for V with the Lambert W function (evaluated
    as scipy.special.wrightomega, overflow-safe), exact up to rounding and with no iteration, so
    no bracket or tolerance to choose (a root find would cost ~10x more per call). Array scaling:
    V = n_series V_cell(I / n_parallel). For ``i_load_a`` above Isc the voltage is negative
    (reverse bias; bypass diodes are not modelled).
    """
    i = _non_negative("i_load_a", i_load_a)
    iph, i0, a = _cell_constants(params, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    v = _cell_voltage(i / params.n_parallel, iph, i0, a, params.rs_ohm, params.rsh_ohm)
    return float(params.n_series * v)


def array_current_a(
    params: SolarArrayHF,
    v_v: float,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
) -> float:
    """Array current [A] at output voltage ``v_v`` (the inverse of :func:`array_voltage_v`)."""
    v = _finite("v_v", v_v)
    iph, i0, a = _cell_constants(params, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    i = _cell_current(v / params.n_series, iph, i0, a, params.rs_ohm, params.rsh_ohm)
    return float(params.n_parallel * i)


def array_isc_a(
    params: SolarArrayHF,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
) -> float:
    """Array short-circuit current [A] (current at V = 0)."""
    return array_current_a(params, 0.0, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)


def array_iv_curve(
    params: SolarArrayHF,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
    n_points: int = 101,
) -> tuple[np.ndarray, np.ndarray]:
    """I-V curve: ``(i_a, v_v)`` at ``n_points`` currents evenly spaced on [0, Isc]."""
    if n_points < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points}")
    iph, i0, a = _cell_constants(params, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    rs, rsh = params.rs_ohm, params.rsh_ohm
    isc_cell = max(float(_cell_current(0.0, iph, i0, a, rs, rsh)), 0.0)
    i_cell = np.linspace(0.0, isc_cell, n_points)
    v_cell = _cell_voltage(i_cell, iph, i0, a, rs, rsh)
    return params.n_parallel * i_cell, params.n_series * np.asarray(v_cell, dtype=float)


def mppt(
    params: SolarArrayHF,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
) -> tuple[float, float, float]:
    """Maximum power point ``(p_w, v_v, i_a)`` by eq:power-solar-mppt, P* = max_I V(I) I.

    Reference implementation: scipy.optimize.minimize_scalar (bounded Brent) over I on
    [0, Isc]. ~0.4 ms per call; :func:`mppt_fast` gives the same point in ~1 us. A dark array
    (no photo-current) returns (0, 0, 0).
    """
    iph, i0, a = _cell_constants(params, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    if iph <= 0.0:
        return 0.0, 0.0, 0.0
    rs, rsh = params.rs_ohm, params.rsh_ohm
    isc = float(_cell_current(0.0, iph, i0, a, rs, rsh))
    res = minimize_scalar(
        lambda i: -i * _cell_voltage(i, iph, i0, a, rs, rsh),
        bounds=(0.0, isc),
        method="bounded",
        options={"xatol": 1e-10 * isc},
    )
    i_cell = float(res.x)
    v_cell = float(_cell_voltage(i_cell, iph, i0, a, rs, rsh))
    ns, npar = params.n_series, params.n_parallel
    return ns * npar * v_cell * i_cell, ns * v_cell, npar * i_cell


def _mpp_newton(iph: float, i0: float, a: float, rs: float, rsh: float) -> tuple[float, float]:
    """Cell MPP (v, i) by Newton's method on dP/dVd = 0 in the diode voltage Vd = V + I Rs.

    In Vd the model is explicit: I = Iph + I0 - I0 e^{Vd/a} - Vd/Rsh and V = Vd - I Rs, so P and
    its first two derivatives are closed-form. Start: the ideal-diode MPP (Rs = 0, Rsh = inf),
    Vd0 = a (W(e (Iph + I0)/I0) - 1). Converges in 3-5 iterations; returns (nan, nan) if not.
    The arithmetic is :func:`mpp_newton_kernel`.
    """
    return mpp_newton_kernel(float(iph), float(i0), float(a), float(rs), float(rsh))


def mppt_fast(
    params: SolarArrayHF,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
) -> tuple[float, float, float]:
    """Same as :func:`mppt` by a few Newton steps on the closed-form dP/dVd; falls back to
    :func:`mppt` if Newton does not converge (not seen in tests). The arithmetic is
    :func:`mppt_kernel` (compiled; :func:`mppt_batch_kernel` over many arrays or samples)."""
    args = _cell_args(irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    p, v, i, status = mppt_kernel(params._cell, *args)
    if status == STATUS_MPP_NO_CONVERGENCE:
        return mppt(params, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)
    _raise_cell_status(status, args[2])
    return p, v, i


def pack_cells(arrays_hf: Sequence[SolarArrayHF]) -> np.ndarray:
    """(J, CELL_N_PARAMS) read-only stack of the arrays' packed cell parameters (layout
    ``CELL_*``), the ``cells`` argument of :func:`mppt_batch_kernel` and of the truth's
    :func:`solar_arrays_kernel`."""
    arrays_hf = list(arrays_hf)
    if not arrays_hf or not all(isinstance(a, SolarArrayHF) for a in arrays_hf):
        raise ValueError("arrays_hf must be a non-empty sequence of SolarArrayHF")
    return _readonly(np.stack([a._cell for a in arrays_hf]))


def mppt_batch(
    arrays_hf: Sequence[SolarArrayHF] | np.ndarray,
    irradiance_w_m2: float,
    cos_theta: np.ndarray,
    temperature_k: np.ndarray,
    shading: np.ndarray | float = 0.0,
    age_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`mppt_fast` over a leading axis: ``(p_w, v_v, i_a)``, each (N,), for N arrays (or
    N samples of one array, e.g. sigma points) at one irradiance and age. ``arrays_hf``: N
    :class:`SolarArrayHF` or their :func:`pack_cells` stack; ``cos_theta``, ``temperature_k``
    and ``shading`` broadcast to (N,). Bit for bit the values of :func:`mppt_fast` row by row
    (one kernel, :func:`mppt_batch_kernel`)."""
    cells = arrays_hf if isinstance(arrays_hf, np.ndarray) else pack_cells(arrays_hf)
    if cells.ndim != 2 or cells.shape[1] != CELL_N_PARAMS:
        raise ValueError(f"cells must have shape (N, {CELL_N_PARAMS}), got {cells.shape}")
    n = cells.shape[0]
    g = _non_negative("irradiance_w_m2", irradiance_w_m2)
    age = _non_negative("age_s", age_s)
    c, t, o = (
        np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (n,)))
        for x in (cos_theta, temperature_k, shading)
    )
    p, v, i = np.empty(n), np.empty(n), np.empty(n)
    status = np.empty(n, dtype=np.int64)
    if mppt_batch_kernel(
        np.ascontiguousarray(cells, dtype=float), g, c, t, o, age, p, v, i, status
    ):
        for j in np.flatnonzero(status):
            if status[j] == STATUS_BAD_INPUT:  # raise with the argument's name and value
                _cell_args(g, c[j], t[j], o[j], age)
            if status[j] != STATUS_MPP_NO_CONVERGENCE:
                _raise_cell_status(int(status[j]), float(t[j]))
            if isinstance(arrays_hf, np.ndarray):
                raise ValueError(
                    f"row {j}: MPP Newton did not converge; pass SolarArrayHF for mppt"
                )
            p[j], v[j], i[j] = mppt(arrays_hf[j], g, float(c[j]), float(t[j]), float(o[j]), age)
    return p, v, i


def mppt_power_w(
    params: SolarArrayHF,
    irradiance_w_m2: float,
    cos_theta: float,
    temperature_k: float,
    shading: float = 0.0,
    age_s: float = 0.0,
) -> float:
    """MPPT power P*_solar [W] (eq:power-solar-mppt), fast path of :func:`mppt_fast`."""
    return mppt_fast(params, irradiance_w_m2, cos_theta, temperature_k, shading, age_s)[0]


def array_efficiency(
    params: SolarArrayHF,
    temperature_k: float,
    irradiance_w_m2: float = SOLAR_IRRADIANCE_1AU_W_M2,
) -> float:
    """xi(T): MPP power over incident power on the cell area, ``P*/(H a p)`` at normal incidence.

    The HF counterpart of the LF e_j (tab:power-subsystem), includes eta; falls with temperature.
    """
    h = _positive("irradiance_w_m2", irradiance_w_m2)
    p = mppt_power_w(params, h, 1.0, temperature_k)
    return p / (h * params.area_m2 * params.packing_fraction)


# --------------------------------------------------------------------------------------------
# 3. Bus
# --------------------------------------------------------------------------------------------


# Bus converter defaults (ConverterParams). The figures that are sourced: a spacecraft solar-array
# peak-power tracker dissipates 4-7 % of the power it processes (SMAD 3rd ed., Wertz & Larson
# 1999, sec. 11.4), i.e. an efficiency of 0.93-0.96; 0.95 at the rated output is taken here.
# The rating covers the default arrays' MPP output at 1 au (about 1.13 kW from the two wings,
# up to 1.2 kW with a body array lit). The split of the loss at rated output into a no-load
# part (1 % of rating), a part proportional to P_out (2 %) and a conduction part (the rest,
# 2.26 %) is this toolkit's assumption, typical of hard-switched PWM converters; it gives the
# usual curve, flat near 0.95 from 40 % to 100 % load and falling at light load (0.89 at 10 %).
CONVERTER_RATED_OUTPUT_W: float = 1200.0
CONVERTER_EFFICIENCY_AT_RATED: float = 0.95
_CONV_P0_W = 0.01 * CONVERTER_RATED_OUTPUT_W
_CONV_K1 = 0.02
_CONV_K2_PER_W = (
    CONVERTER_RATED_OUTPUT_W / CONVERTER_EFFICIENCY_AT_RATED
    - CONVERTER_RATED_OUTPUT_W
    - _CONV_P0_W
    - _CONV_K1 * CONVERTER_RATED_OUTPUT_W
) / CONVERTER_RATED_OUTPUT_W**2


@dataclass(frozen=True)
class ConverterParams:
    """Bus converter (solar-array MPPT regulator) loss model, defined on the OUTPUT side.

    ``P_loss(P_out) = p_fixed_loss_w + k_proportional P_out + k_conduction_per_w P_out^2`` and
    ``P_in = P_out + P_loss(P_out)``: fixed losses (control, gate drive, core; the no-load
    input), losses proportional to the output current at a fixed bus voltage (switching, diode
    drops) and conduction losses in the square of the current (Erickson & Maksimovic,
    Fundamentals of Power Electronics, 2nd ed., ch. 3 and 4; the k_proportional = 0 case is
    V. Vorperian's (JPL) two-parameter formula, no-load loss plus a loss in (P_out / P_max)^2).

    The loss is a function of the output; :func:`converter_output_w` inverts ``P_in(P_out)``
    exactly for a given input, :func:`converter_input_w` evaluates it. ``p_rated_w`` is the
    nominal (rated) output; the defaults give 0.950 there (module constants above).
    """

    p_fixed_loss_w: float = _CONV_P0_W
    k_proportional: float = _CONV_K1
    k_conduction_per_w: float = _CONV_K2_PER_W
    p_rated_w: float = CONVERTER_RATED_OUTPUT_W

    def __post_init__(self) -> None:
        _non_negative("p_fixed_loss_w", self.p_fixed_loss_w)
        _non_negative("k_proportional", self.k_proportional)
        _non_negative("k_conduction_per_w", self.k_conduction_per_w)
        _positive("p_rated_w", self.p_rated_w)
        kpar = np.empty(3)  # layout CONV_*, for the kernels (an attribute, not a field)
        kpar[CONV_P_FIXED_LOSS_W] = self.p_fixed_loss_w
        kpar[CONV_K_PROPORTIONAL] = self.k_proportional
        kpar[CONV_K_CONDUCTION_PER_W] = self.k_conduction_per_w
        object.__setattr__(self, "_kpar", _readonly(kpar))


def converter_loss_w(p_out_w: float, params: ConverterParams) -> float:
    """Converter loss [W] while it delivers ``p_out_w`` to the bus (the no-load loss at 0)."""
    return converter_loss_kernel(_non_negative("p_out_w", p_out_w), params._kpar)


def converter_input_w(p_out_w: float, params: ConverterParams) -> float:
    """Input power [W] the converter draws to deliver ``p_out_w``: ``P_out + P_loss(P_out)``."""
    return converter_input_kernel(_non_negative("p_out_w", p_out_w), params._kpar)


def converter_output_w(p_in_w: float, params: ConverterParams) -> float:
    """Power [W] delivered to the bus for an input (MPPT array power) ``p_in_w``.

    The exact inverse of :func:`converter_input_w`: the positive root of
    ``k2 P_out^2 + (1 + k1) P_out - (P_in - P0) = 0``, written
    ``2 (P_in - P0) / ((1 + k1) + sqrt((1 + k1)^2 + 4 k2 (P_in - P0)))`` (stable as k2 -> 0).
    An input that does not cover the no-load loss, ``P_in <= P0``, delivers nothing (and is all
    dissipated), so ``P_in = P_out + P_loss`` holds for every input and zero in gives zero out.
    Continuous and non-decreasing in ``p_in_w``, strictly increasing above P0.
    """
    return converter_output_kernel(_non_negative("p_in_w", p_in_w), params._kpar)


def converter_efficiency_at_output(p_out_w: float, params: ConverterParams) -> float:
    """Efficiency ``P_out / P_in`` at output ``p_out_w`` (a datasheet's efficiency vs load)."""
    p = _non_negative("p_out_w", p_out_w)
    p_in = converter_input_w(p, params)
    return p / p_in if p_in > 0.0 else 1.0 / (1.0 + params.k_proportional)


def bus_conversion_efficiency(p_in_w: float, params: ConverterParams) -> float:
    """mu of eq:power-net-hf at INPUT power ``p_in_w``: ``converter_output_w(P_in) / P_in``.

    0 for an input at or below the no-load loss; at zero input the limit from above, which is
    0 when P0 > 0 and ``1/(1 + k1)`` for a converter without fixed loss.
    """
    p = _non_negative("p_in_w", p_in_w)
    if p == 0.0:
        return 0.0 if params.p_fixed_loss_w > 0.0 else 1.0 / (1.0 + params.k_proportional)
    return converter_output_w(p, params) / p


def _loads_w(loads_on: np.ndarray, ratings_w: np.ndarray) -> float:
    on = np.asarray(loads_on)
    r = np.asarray(ratings_w, dtype=float)
    if on.shape != r.shape or on.ndim != 1:
        raise ValueError(f"loads_on {on.shape} and ratings_w {r.shape} must be 1-D, same shape")
    return portable.dot(r, on.astype(float))


def net_power_lf_w(p_solar_w: float, loads_on: np.ndarray, ratings_w: np.ndarray) -> float:
    """LF net power [W], ``P_solar - sum_c 1_c P_c`` (eq:power-net-lf)."""
    return _finite("p_solar_w", p_solar_w) - _loads_w(loads_on, ratings_w)


def net_power_hf_w(
    p_solar_mppt_w: float, mu: float, loads_on: np.ndarray, ratings_w: np.ndarray
) -> float:
    """HF net power [W], ``mu P*_solar - sum_c 1_c P_c`` (eq:power-net-hf)."""
    m = _in_range("mu", mu, 0.0, 1.0)
    return m * _finite("p_solar_mppt_w", p_solar_mppt_w) - _loads_w(loads_on, ratings_w)


def energy_wh(p_w: float, dt_s: float) -> float:
    """Energy [Wh] of a power held over ``dt_s`` (eq:power-net-energy-lf, 1/3600 J -> Wh)."""
    return energy_wh_kernel(_finite("p_w", p_w), _non_negative("dt_s", dt_s))


# --------------------------------------------------------------------------------------------
# 4. Battery
# --------------------------------------------------------------------------------------------

#: Open-circuit voltage of one Li-ion cell (NMC/NCA 18650 class) vs state of charge, 3.0-4.2 V.
#: Rounded values representative of published low-rate OCV curves of this chemistry (e.g.
#: Plett 2015, Battery Management Systems vol. I, ch. 2); an illustrative table, not one
#: datasheet. Interpolated linearly. The window lies inside the 18650 NCA datasheet window
#: (Panasonic NCR18650B: 4.20 V CC-CV charge, 2.5 V discharge cut-off, 3.6 V nominal).
LIION_SOC_TABLE: tuple[float, ...] = (
    0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 0.95, 1.0,
)  # fmt: skip
LIION_OCV_TABLE_V: tuple[float, ...] = (
    3.00, 3.30, 3.45, 3.55, 3.62, 3.68, 3.74, 3.82, 3.90, 3.98, 4.07, 4.13, 4.20,
)  # fmt: skip


def _mean_ocv_v(soc_table: Sequence[float], ocv_table_v: Sequence[float]) -> float:
    """Mean of a piecewise-linear OCV over SoC in [0, 1] [V] (trapezoid rule: exact)."""
    s, o = soc_table, ocv_table_v
    return sum(0.5 * (o[k] + o[k + 1]) * (s[k + 1] - s[k]) for k in range(len(s) - 1))


# --- Pack impedance: first-order Thevenin model (R0 in series with one R1 || C1 pair) ----------
# Model: Plett 2015, Battery Management Systems vol. I, ch. 2 (the "equivalent-circuit cell
# model": OCV(z), series R0, diffusion RC pairs, coulombic efficiency); Chen & Rincon-Mora 2006,
# "Accurate electrical battery model capable of predicting runtime and I-V performance", IEEE
# Trans. Energy Convers. 21(2):504-511.
# Figures: Chen & Rincon-Mora's measured parameters of their 850 mAh Li-ion polymer cell
# (TCL PL-383562), their fitted functions of SoC evaluated at SoC 0.5:
#   R_series = 0.1562 exp(-24.37 z) + 0.07446 ohm                       -> 74.46 mOhm
#   R_ts     = 0.3208 exp(-29.14 z) + 0.04669 ohm, C_ts = -752.9 exp(-13.51 z) + 703.6 F
#                                                       -> 46.69 mOhm, 702.7 F (tau 32.8 s)
#   R_tl     = 6.603 exp(-155.2 z) + 0.04984 ohm, C_tl = -6056 exp(-27.12 z) + 4475 F
#                                                       -> 49.84 mOhm, 4475 F (tau 223 s)
# Their two RC pairs are lumped into one: R1 = R_ts + R_tl (same steady polarisation, so the same
# I^2 R loss in a long step) and tau1 = (R_ts tau_ts + R_tl tau_tl) / R1 = 131 s (same area under
# the step response, i.e. the same energy held in the capacitors at steady state).
_REF_CELL_CAPACITY_AH: float = 0.85
_REF_Z: float = 0.5
_REF_R_SERIES_OHM: float = 0.1562 * math.exp(-24.37 * _REF_Z) + 0.07446
_REF_R_TS_OHM: float = 0.3208 * math.exp(-29.14 * _REF_Z) + 0.04669
_REF_C_TS_F: float = -752.9 * math.exp(-13.51 * _REF_Z) + 703.6
_REF_R_TL_OHM: float = 6.603 * math.exp(-155.2 * _REF_Z) + 0.04984
_REF_C_TL_F: float = -6056.0 * math.exp(-27.12 * _REF_Z) + 4475.0
_REF_R1_OHM: float = _REF_R_TS_OHM + _REF_R_TL_OHM
_REF_TAU1_S: float = (
    _REF_R_TS_OHM * _REF_R_TS_OHM * _REF_C_TS_F + _REF_R_TL_OHM * _REF_R_TL_OHM * _REF_C_TL_F
) / _REF_R1_OHM

# Pack: 8s1p, a 28-V class bus (24.0-33.6 V over the OCV table). With the paper's 40 Wh per
# battery (sec. "Spacecraft design": two 40 Wh Li-ion batteries) the cell capacity follows:
# 40 Wh / (8 x 3.7445 V mean OCV) = 1.335 Ah per cell (an 18650 cell of today, e.g. the
# Panasonic NCR18650B at 3.35 Ah typ. / 3.6 V, would make 8s1p a 100 Wh battery, or 4s1p a 50 Wh
# one on a 15-V bus). The cell is the reference cell's design on a 1.335/0.85 times larger
# electrode (equivalently 1.571 reference cells in parallel): resistances scale by 0.85/1.335,
# capacitances by 1.335/0.85, tau1 unchanged; in series, R x 8 and C / 8.
PACK_N_SERIES: int = 8
PACK_CAPACITY_WH: float = 40.0
PACK_CELL_CAPACITY_AH: float = PACK_CAPACITY_WH / (
    PACK_N_SERIES * _mean_ocv_v(LIION_SOC_TABLE, LIION_OCV_TABLE_V)
)
_CELL_SCALE: float = _REF_CELL_CAPACITY_AH / PACK_CELL_CAPACITY_AH
PACK_R0_OHM: float = PACK_N_SERIES * _REF_R_SERIES_OHM * _CELL_SCALE  # 0.3792 ohm
PACK_R1_OHM: float = PACK_N_SERIES * _REF_R1_OHM * _CELL_SCALE  # 0.4916 ohm
PACK_C1_F: float = _REF_TAU1_S / PACK_R1_OHM  # 266.5 F (tau1 = 131.0 s)
#: Coulombic (faradaic) efficiency on charge: the fraction of the charging current stored, the
#: rest lost to side reactions. Li-ion cells are typically at or above 0.99 (Plett 2015, vol. I,
#: ch. 2; his cell models apply eta on charge only and take 1 on discharge, as here).
LIION_COULOMBIC_EFFICIENCY: float = 0.99


@dataclass(frozen=True)
class BatteryParams:
    """Li-ion battery (one pack of ``n_series`` cells): OCV(SoC), R0 and one R1 || C1 pair.

    ``capacity_wh`` 40 (REFERENCE-PARAMETERS: 2 x 40 Wh; use 80 for both packs as one), charge /
    discharge efficiencies 0.96 / 0.96 (MuSCAT DART file) for the LF model (eq:power-charge-lf).

    HF model (first-order Thevenin, Plett 2015 vol. I ch. 2; Chen & Rincon-Mora 2006), I > 0
    charging: terminal voltage ``V = OCV(z) + I R0 + v1``, polarisation ``dv1/dt = -v1/(R1 C1) +
    I/C1`` (held per battery in the truth state, ``TruthState.battery_polarization_v``), and
    ``dz/dt = eta_c I / (3600 Q)`` on charge, ``I / (3600 Q)`` on discharge. ``r_int_ohm`` is
    R0, ``r1_ohm`` and ``c1_f`` the pair, ``coulombic_efficiency`` eta_c; the defaults are the
    8s1p pack of the module constants above (the reference cell's impedance scaled to the pack's
    1.335 Ah cells). Round trip at 1 A between SoC 0.2 and 0.8: 0.936 (tests/test_battery_hf.py).

    Fade (illustrative defaults of typical order for Li-ion): ``fade_per_year`` calendar,
    ``fade_per_efc`` per equivalent full cycle (one EFC = 2 x capacity_ah of throughput);
    E_max = E0 (1-f_y)^years (1-f_c)^EFC.

    Derived: ``nominal_voltage_v = n_series * mean OCV over SoC`` (so that the stored energy
    from SoC 0 to 1 at OCV equals ``capacity_wh`` exactly), ``capacity_ah`` and ``tau1_s``.
    """

    capacity_wh: float = PACK_CAPACITY_WH
    eta_charge: float = 0.96
    eta_discharge: float = 0.96
    n_series: int = PACK_N_SERIES
    soc_table: tuple[float, ...] = LIION_SOC_TABLE
    ocv_table_v: tuple[float, ...] = LIION_OCV_TABLE_V
    r_int_ohm: float = PACK_R0_OHM
    r1_ohm: float = PACK_R1_OHM
    c1_f: float = PACK_C1_F
    coulombic_efficiency: float = LIION_COULOMBIC_EFFICIENCY
    fade_per_year: float = 0.02
    fade_per_efc: float = 2e-4
    i_max_charge_a: float = 1.4
    i_max_discharge_a: float = 2.8
    nominal_voltage_v: float = field(init=False)
    capacity_ah: float = field(init=False)
    tau1_s: float = field(init=False)
    _cum_wh_per_ah: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _positive("capacity_wh", self.capacity_wh)
        for fname in ("eta_charge", "eta_discharge", "coulombic_efficiency"):
            v = _in_range(fname, getattr(self, fname), 0.0, 1.0)
            if v == 0.0:
                raise ValueError(f"{fname} must be in (0, 1], got 0")
        if isinstance(self.n_series, bool) or not isinstance(self.n_series, int | np.integer):
            raise ValueError(f"n_series must be an integer >= 1, got {self.n_series!r}")
        if self.n_series < 1:
            raise ValueError(f"n_series must be an integer >= 1, got {self.n_series!r}")
        s = tuple(float(x) for x in self.soc_table)
        o = tuple(float(x) for x in self.ocv_table_v)
        if len(s) < 2 or len(s) != len(o):
            raise ValueError("soc_table and ocv_table_v must have the same length >= 2")
        if s[0] != 0.0 or s[-1] != 1.0 or any(b <= a for a, b in itertools.pairwise(s)):
            raise ValueError("soc_table must increase strictly from 0 to 1")
        if not all(math.isfinite(v) and v > 0.0 for v in o) or any(
            b < a for a, b in itertools.pairwise(o)
        ):
            raise ValueError("ocv_table_v must be positive, finite and non-decreasing")
        _non_negative("r_int_ohm", self.r_int_ohm)
        _non_negative("r1_ohm", self.r1_ohm)
        _positive("c1_f", self.c1_f)
        _in_range("fade_per_year", self.fade_per_year, 0.0, 0.999)
        _in_range("fade_per_efc", self.fade_per_efc, 0.0, 0.999)
        _positive("i_max_charge_a", self.i_max_charge_a)
        _positive("i_max_discharge_a", self.i_max_discharge_a)
        # Cumulative integral of cell OCV over SoC at the nodes [V] (exact for linear pieces).
        cum = [0.0]
        for k in range(len(s) - 1):
            cum.append(cum[-1] + 0.5 * (o[k] + o[k + 1]) * (s[k + 1] - s[k]))
        object.__setattr__(self, "soc_table", s)
        object.__setattr__(self, "ocv_table_v", o)
        object.__setattr__(self, "_cum_wh_per_ah", tuple(cum))
        v_nom = self.n_series * cum[-1]
        object.__setattr__(self, "nominal_voltage_v", v_nom)
        object.__setattr__(self, "capacity_ah", self.capacity_wh / v_nom)
        object.__setattr__(self, "tau1_s", float(self.r1_ohm) * float(self.c1_f))
        # Packed once for the kernels (layout BATT_*): attributes, not fields.
        kpar = np.empty(14)
        kpar[BATT_CAPACITY_WH] = self.capacity_wh
        kpar[BATT_ETA_CHARGE] = self.eta_charge
        kpar[BATT_ETA_DISCHARGE] = self.eta_discharge
        kpar[BATT_N_SERIES] = self.n_series
        kpar[BATT_R0_OHM] = self.r_int_ohm
        kpar[BATT_R1_OHM] = self.r1_ohm
        kpar[BATT_TAU1_S] = self.tau1_s
        kpar[BATT_COULOMBIC_EFFICIENCY] = self.coulombic_efficiency
        kpar[BATT_FADE_PER_YEAR] = self.fade_per_year
        kpar[BATT_FADE_PER_EFC] = self.fade_per_efc
        kpar[BATT_I_MAX_CHARGE_A] = self.i_max_charge_a
        kpar[BATT_I_MAX_DISCHARGE_A] = self.i_max_discharge_a
        kpar[BATT_NOMINAL_VOLTAGE_V] = self.nominal_voltage_v
        kpar[BATT_CAPACITY_AH] = self.capacity_ah
        object.__setattr__(self, "_kpar", _readonly(kpar))
        object.__setattr__(self, "_ksoc", _readonly(np.array(s)))
        object.__setattr__(self, "_kocv", _readonly(np.array(o)))
        object.__setattr__(self, "_kcum", _readonly(np.array(cum)))
        object.__setattr__(self, "_kargs", (self._kpar, self._ksoc, self._kocv))

    @property
    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(bpar, soc_table, ocv_table)``: the packed parameters the battery kernels take
        (layout ``BATT_*``; read-only arrays)."""
        return self._kargs


def _check_soc(soc: float) -> float:
    return _in_range("soc", soc, 0.0, 1.0)


def ocv_v(soc: float, params: BatteryParams) -> float:
    """Pack open-circuit voltage [V] at state of charge ``soc`` (linear in the OCV table)."""
    return ocv_kernel(_check_soc(soc), params._kpar, params._ksoc, params._kocv)


def polarization_decay(dt_s: float, params: BatteryParams) -> float:
    """``exp(-dt/tau1)``, the fraction of the polarisation voltage left after ``dt_s`` at zero
    current (0 for a pack without RC pair, R1 = 0)."""
    return polarization_decay_kernel(_non_negative("dt_s", dt_s), params.tau1_s)


def _step_mean_weight(dt_s: float, params: BatteryParams) -> float:
    """phi = mean of exp(-t/tau1) over a step of ``dt_s``, ``(tau/dt)(1 - exp(-dt/tau))``
    (-> 1 as dt -> 0; 0 over a finite step with R1 = 0)."""
    return step_mean_weight_kernel(float(dt_s), params.tau1_s)


def polarization_step_v(v1_v: float, i_a: float, dt_s: float, params: BatteryParams) -> float:
    """Polarisation voltage [V] after ``dt_s`` at constant current ``i_a`` (> 0 charging).

    Exact solution of ``dv1/dt = -v1/(R1 C1) + I/C1`` over the step (exponential, zero-order
    hold on I; Plett 2015 vol. I ch. 2): ``v1' = v1 e^{-dt/tau} + I R1 (1 - e^{-dt/tau})``, so
    one step of 2 dt equals two steps of dt and the result does not depend on the step size.
    """
    v1 = _finite("v1_v", v1_v)
    i = _finite("i_a", i_a)
    return polarization_step_kernel(v1, i, _non_negative("dt_s", dt_s), params._kpar)


def polarization_mean_v(v1_v: float, i_a: float, dt_s: float, params: BatteryParams) -> float:
    """Time average [V] of the polarisation voltage over the step of :func:`polarization_step_v`,
    ``I R1 + (v1 - I R1) phi`` with ``phi = (tau/dt)(1 - e^{-dt/tau})`` (``v1`` itself at dt = 0)."""
    v1 = _finite("v1_v", v1_v)
    i = _finite("i_a", i_a)
    return polarization_mean_kernel(v1, i, _non_negative("dt_s", dt_s), params._kpar)


def terminal_voltage_v(soc: float, i_a: float, params: BatteryParams, v1_v: float = 0.0) -> float:
    """Terminal voltage [V], ``OCV(soc) + I R0 + v1`` (I > 0 charging; ``v1_v`` the
    polarisation voltage, 0 for a rested battery)."""
    x = _check_soc(soc)
    return terminal_voltage_kernel(
        x, _finite("i_a", i_a), _finite("v1_v", v1_v), *params.kernel_args
    )


def step_terminal_voltage_v(
    soc: float, i_a: float, dt_s: float, params: BatteryParams, v1_v: float = 0.0
) -> float:
    """Terminal voltage [V] averaged over a power step of ``dt_s`` at constant current ``i_a``
    from polarisation ``v1_v``: ``OCV(soc) + I R0 + mean v1`` (OCV held at the step's start), so
    that ``I * step_terminal_voltage_v * dt`` is the terminal energy of the step."""
    x = _check_soc(soc)
    i = _finite("i_a", i_a)
    v1 = _finite("v1_v", v1_v)
    dt = _non_negative("dt_s", dt_s)
    return step_terminal_voltage_kernel(x, i, dt, v1, *params.kernel_args)


def _emf_and_resistance(
    soc: float, params: BatteryParams, v1_v: float, dt_s: float
) -> tuple[float, float]:
    """Step-averaged source: mean terminal voltage = E + I R with ``E = OCV + phi v1`` and
    ``R = R0 + R1 (1 - phi)`` (linear in I at fixed start state)."""
    v1 = _finite("v1_v", v1_v)
    dt = _non_negative("dt_s", dt_s)
    e, r = emf_and_resistance_kernel(_check_soc(soc), v1, dt, *params.kernel_args)
    if not e > 0.0:
        raise ValueError(f"v1_v = {v1} V leaves no positive source voltage (OCV + phi v1 = {e})")
    return e, r


def max_discharge_power_w(
    soc: float, params: BatteryParams, v1_v: float = 0.0, dt_s: float = 0.0
) -> float:
    """Largest power the pack can deliver at its terminals, ``E^2/(4R)`` [W] (inf if R = 0),
    with E and R of :func:`current_for_power_a` (instantaneous at dt = 0: ``OCV + v1``, R0)."""
    e, r = _emf_and_resistance(soc, params, v1_v, dt_s)
    return max_discharge_power_kernel(e, r)


def current_for_power_a(
    p_batt_w: float,
    soc: float,
    params: BatteryParams,
    v1_v: float = 0.0,
    dt_s: float = 0.0,
    clip: bool = True,
) -> float:
    """Constant battery current [A] that puts ``p_batt_w`` into the terminals (> 0 charging),
    on average over a step of ``dt_s`` that starts at polarisation ``v1_v``.

    Over the step the mean terminal voltage is linear in I (:func:`step_terminal_voltage_v`):
    ``E + I R`` with ``E = OCV + phi v1`` and ``R = R0 + R1 (1 - phi)``, phi = ``(tau/dt)(1 -
    e^{-dt/tau})``; at ``dt_s = 0`` (instantaneous) ``E = OCV + v1``, ``R = R0``. Solves
    ``(E + I R) I = P``: ``I = 2P / (E + sqrt(E^2 + 4 R P))``, the smaller-magnitude root in the
    form that is stable as R -> 0. A discharge demand beyond P_max = E^2/(4R) has no solution:
    with ``clip=True`` the current of P_max, ``-E/(2R)``, is returned (the pack delivers P_max,
    the caller sees less power than asked); with ``clip=False`` ValueError. The current limits
    ``i_max_*`` are not applied here (see :func:`clip_current_a`).
    """
    p = _finite("p_batt_w", p_batt_w)
    e, r = _emf_and_resistance(soc, params, v1_v, dt_s)
    i, status = current_from_source_kernel(p, e, r, bool(clip))
    if status == STATUS_OVER_MAX_POWER:
        raise ValueError(
            f"p_batt_w = {p} W exceeds the maximum discharge power {e * e / (4 * r)} W"
        )
    return i


def clip_current_a(i_a: float, params: BatteryParams) -> float:
    """Current limited to [-i_max_discharge_a, i_max_charge_a]."""
    return clip_current_kernel(_finite("i_a", i_a), params._kpar)


def stored_energy_wh(soc: float, params: BatteryParams, capacity_ah: float | None = None) -> float:
    """Chemical energy [Wh] stored between SoC 0 and ``soc``: ``Q_max * int_0^soc OCV ds``.

    Exact for the piecewise-linear OCV. Equals ``capacity_wh`` at soc = 1 with the nominal
    capacity. Used for energy balance checks.
    """
    x = _check_soc(soc)
    q = params.capacity_ah if capacity_ah is None else _positive("capacity_ah", capacity_ah)
    return stored_energy_kernel(x, q, params._kpar, params._ksoc, params._kocv, params._kcum)


def soc_step_lf(
    soc: float, e_net_wh: float, params: BatteryParams, capacity_wh: float | None = None
) -> float:
    """LF SoC update (eq:power-charge-lf), clipped to [0, 1].

    dQ = e+ E_net / E_max if E_net > 0, else E_net / (e- E_max); ``capacity_wh`` overrides
    E_max (default ``params.capacity_wh``, the paper's constant hat-E_max).
    """
    x = _check_soc(soc)
    e = _finite("e_net_wh", e_net_wh)
    emax = params.capacity_wh if capacity_wh is None else _positive("capacity_wh", capacity_wh)
    return soc_step_lf_kernel(x, e, emax, params._kpar)


def soc_step_hf(
    soc: float,
    i_batt_a: float,
    dt_s: float,
    capacity_ah: float,
    coulombic_efficiency: float = 1.0,
) -> float:
    """HF SoC update by Coulomb counting (eq:power-charge-hf), clipped to [0, 1].

    dQ = eta_c I dt / (3600 Q_max) on charge (I > 0) and I dt / (3600 Q_max) on discharge, I
    constant over the step; ``coulombic_efficiency`` eta_c is the faradaic efficiency on charge
    (pass ``BatteryParams.coulombic_efficiency``; the default 1 is ideal Coulomb counting, the
    onboard estimator's view). Deviation: the paper divides the charge (A s) by 3600 E_max with
    E_max in Wh, which is dimensionally consistent only for a capacity in Ah; here
    ``capacity_ah`` is that capacity (Wh / nominal voltage, ``BatteryParams.capacity_ah`` or
    :func:`capacity_ah_at`). The energy losses are those of the terminal model (I^2 R0, the
    polarisation R1) and the (1 - eta_c) of the charge.
    """
    x = _check_soc(soc)
    i = _finite("i_batt_a", i_batt_a)
    dt = _non_negative("dt_s", dt_s)
    q = _positive("capacity_ah", capacity_ah)
    eta = _in_range("coulombic_efficiency", coulombic_efficiency, 0.0, 1.0)
    return soc_step_hf_kernel(x, i, dt, q, eta)


def capacity_wh_at(params: BatteryParams, age_s: float, throughput_ah: float) -> float:
    """Time-varying capacity E_max(t) [Wh] after ``age_s`` and ``throughput_ah`` of charge moved
    (both directions): ``E0 (1 - f_year)^years (1 - f_efc)^(throughput / (2 Q0))``."""
    age = _non_negative("age_s", age_s)
    thr = _non_negative("throughput_ah", throughput_ah)
    return capacity_wh_kernel(age, thr, params._kpar)


def capacity_ah_at(params: BatteryParams, age_s: float, throughput_ah: float) -> float:
    """:func:`capacity_wh_at` in Ah (divided by the nominal voltage), for :func:`soc_step_hf`."""
    return capacity_wh_at(params, age_s, throughput_ah) / params.nominal_voltage_v


# --------------------------------------------------------------------------------------------
# 5. Batched wrappers (sigma points, Monte Carlo samples): the same kernels over a leading axis
# --------------------------------------------------------------------------------------------


def _batch(**named) -> tuple[np.ndarray, ...]:
    """The arguments as contiguous float arrays broadcast to one 1-D batch shape (N,)."""
    arrays = [np.asarray(v, dtype=float) for v in named.values()]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    if len(shape) != 1:
        raise ValueError(
            f"{', '.join(named)} must broadcast to one 1-D batch, got shapes "
            f"{[a.shape for a in arrays]}"
        )
    return tuple(np.ascontiguousarray(np.broadcast_to(a, shape)) for a in arrays)


def _check_batch(name: str, a: np.ndarray, lo: float = -math.inf, hi: float = math.inf) -> None:
    """Every element finite and in [lo, hi] (``lo = 0`` with ``hi = inf`` means >= 0)."""
    ok = np.isfinite(a) & (a >= lo) & (a <= hi)
    if not np.all(ok):
        j = int(np.flatnonzero(~ok)[0])
        raise ValueError(f"{name}[{j}] must be finite and in [{lo}, {hi}], got {a[j]!r}")


def ocv_v_batch(soc: np.ndarray, params: BatteryParams) -> np.ndarray:
    """:func:`ocv_v` over a 1-D array of SoC (same kernel, bit for bit)."""
    (x,) = _batch(soc=soc)
    _check_batch("soc", x, 0.0, 1.0)
    out = np.empty(x.shape[0])
    ocv_batch_kernel(x, *params.kernel_args, out)
    return out


def current_for_power_a_batch(
    p_batt_w: np.ndarray,
    soc: np.ndarray,
    params: BatteryParams,
    v1_v: np.ndarray | float = 0.0,
    dt_s: float = 0.0,
    clip: bool = True,
) -> np.ndarray:
    """:func:`current_for_power_a` over a leading axis (``p_batt_w``, ``soc`` and ``v1_v``
    broadcast to one length N; one ``dt_s``); the same kernel, bit for bit."""
    p, x, v1 = _batch(p_batt_w=p_batt_w, soc=soc, v1_v=v1_v)
    _check_batch("soc", x, 0.0, 1.0)
    _check_batch("p_batt_w", p)
    _check_batch("v1_v", v1)
    dt = _non_negative("dt_s", dt_s)
    out = np.empty(x.shape[0])
    status = np.empty(x.shape[0], dtype=np.int64)
    if current_for_power_batch_kernel(p, x, v1, dt, bool(clip), *params.kernel_args, out, status):
        j = int(np.flatnonzero(status)[0])
        current_for_power_a(p[j], x[j], params, v1[j], dt, clip)  # raises with the reason
        raise ValueError(f"row {j}: current_for_power_a failed (kernel status {status[j]})")
    return out


def soc_step_hf_batch(
    soc: np.ndarray,
    i_batt_a: np.ndarray,
    dt_s: float,
    capacity_ah: np.ndarray | float,
    coulombic_efficiency: float = 1.0,
) -> np.ndarray:
    """:func:`soc_step_hf` over a leading axis (``soc``, ``i_batt_a``, ``capacity_ah``
    broadcast to one length N); the same kernel, bit for bit."""
    x, i, q = _batch(soc=soc, i_batt_a=i_batt_a, capacity_ah=capacity_ah)
    _check_batch("soc", x, 0.0, 1.0)
    _check_batch("i_batt_a", i)
    _check_batch("capacity_ah", q, 0.0)
    if not np.all(q > 0.0):
        raise ValueError("capacity_ah must be > 0")
    dt = _non_negative("dt_s", dt_s)
    eta = _in_range("coulombic_efficiency", coulombic_efficiency, 0.0, 1.0)
    out = np.empty(x.shape[0])
    soc_step_hf_batch_kernel(x, i, dt, q, eta, out)
    return out


class BatteryStep(NamedTuple):
    """One power step of N batteries (or N samples of one), :func:`battery_step_batch`."""

    soc: np.ndarray  # SoC at the end of the step
    polarization_v: np.ndarray  # v1 at the end of the step (0 at low fidelity)
    current_a: np.ndarray  # constant current over the step, > 0 charging
    delivered_w: np.ndarray  # step-mean terminal power, > 0 into the battery
    capacity_wh: np.ndarray  # E_max(t) used in the step (fade and capacity scale)
    terminal_voltage_v: np.ndarray  # at the end of the step (OCV(soc') + I R0 + v1')


def battery_step_batch(
    p_batt_w: np.ndarray,
    soc: np.ndarray,
    params: BatteryParams,
    dt_s: float,
    v1_v: np.ndarray | float = 0.0,
    age_s: float = 0.0,
    throughput_ah: np.ndarray | float = 0.0,
    capacity_scale: np.ndarray | float = 1.0,
    high_fidelity: bool = True,
) -> BatteryStep:
    """The truth's battery step (:class:`sim.electrical.PowerSystem`, per battery) over a leading
    axis: the current that delivers ``p_batt_w`` on average over the step (polarisation and
    P_max clipping), the current limits, a full battery refusing charge and an empty one giving
    none, then Coulomb counting with coulombic efficiency and the exact polarisation update (HF)
    or the LF energy balance, with the faded capacity ``capacity_wh_at(age, throughput) *
    capacity_scale``. One kernel, :func:`battery_step_kernel`, shared with the truth."""
    p, x, v1, thr, scale = _batch(
        p_batt_w=p_batt_w,
        soc=soc,
        v1_v=v1_v,
        throughput_ah=throughput_ah,
        capacity_scale=capacity_scale,
    )
    n = x.shape[0]
    dt = _non_negative("dt_s", dt_s)
    age = _non_negative("age_s", age_s)
    out = [np.empty(n) for _ in range(6)]
    status = np.empty(n, dtype=np.int64)
    hf = bool(high_fidelity)
    if battery_step_batch_kernel(
        p, x, v1, thr, scale, dt, age, hf, *params.kernel_args, *out, status
    ):
        j = int(np.flatnonzero(status)[0])
        raise ValueError(
            f"row {j}: battery step failed ({_STATUS_TEXT.get(int(status[j]), status[j])}): "
            f"p_batt_w={p[j]!r}, soc={x[j]!r}, v1_v={v1[j]!r}, throughput_ah={thr[j]!r}, "
            f"capacity_scale={scale[j]!r}, dt_s={dt!r}, age_s={age!r}"
        )
    return BatteryStep(*out)


_STATUS_TEXT = {
    STATUS_BAD_INPUT: "an argument is outside its domain (NaN, negative, SoC outside [0, 1], "
    "capacity not > 0)",
    STATUS_CELL_TEMPERATURE: "temperature outside the linear cell model",
    STATUS_CELL_NO_DIODE: "cell parameters give no valid diode",
    STATUS_MPP_NO_CONVERGENCE: "MPP Newton did not converge",
    STATUS_NO_SOURCE_VOLTAGE: "no positive source voltage (OCV + phi v1 <= 0)",
    STATUS_OVER_MAX_POWER: "discharge demand beyond the maximum power",
}


# --------------------------------------------------------------------------------------------
# 6. Compiled kernels
# --------------------------------------------------------------------------------------------
#
# One kernel per model (DESIGN.md, "Fast where it runs often"): unchecked (beyond the domain
# checks that decide a status code), allocation-free, compiled with numba (cache=True, no
# fastmath: the operations are those of the former pure-Python code, in the same order, so the
# results are the same IEEE doubles), called by the checking wrappers above and by the truth
# (sim.electrical.PowerSystem through solar_arrays_kernel and bus_step_kernel). Scalar kernels
# return tuples; batched ones write into output arrays passed in and return the number of rows
# with a non-zero status.


@numba.njit(cache=True)
def wright_omega_kernel(x):
    """Wright omega function of a real argument, ``omega + log(omega) = x`` (so ``W(e^x)``).

    The algorithm of scipy.special.wrightomega for real input (Lawrence, Corless & Jeffrey 2012,
    ACM TOMS 38(3):20: a starting value on three intervals and one or two Fritsch-Shafer-Crowley
    iterations), written out so that it compiles; it gives scipy's doubles bit for bit (tested).
    """
    if x != x:
        return x
    if math.isinf(x):
        return x if x > 0.0 else 0.0
    if x < -50.0:
        return math.exp(x)  # exp(x) is omega(x) to double precision
    if x > 1e20:
        return x
    if x < -2.0:
        w = math.exp(x)
    elif x < 1.0:
        w = math.exp(2.0 * (x - 1.0) / 3.0)
    else:
        w = math.log(x)
        w = x - w + w / x
    w, r, wp1 = _fsc_iteration(x, w)
    # A second iteration if needed, by the condition number (as scipy).
    if abs((2.0 * w * w - 8.0 * w - 1.0) * abs(r) ** 4.0) >= _TWO_ITER_TOL * abs(wp1) ** 6.0:
        w = _fsc_iteration(x, w)[0]
    return w


@numba.njit(cache=True)
def _fsc_iteration(x, w):
    """One Fritsch-Shafer-Crowley iteration for ``w + log(w) = x``: ``(w', r, w + 1)``."""
    r = x - w - math.log(w)
    wp1 = w + 1.0
    q = 2.0 * wp1 * (wp1 + 2.0 / 3.0 * r)
    return w * (1.0 + r / wp1 * (q - r) / (q - 2.0 * r)), r, wp1


_TWO_ITER_TOL = float(np.finfo(float).eps) * 72.0  # scipy: DBL_EPSILON * 72


# --- solar arrays -----------------------------------------------------------------------------


@numba.njit(cache=True)
def _normal_at(geom, j, angle, ca, sa):
    """Row ``j`` of :meth:`SolarArrays.normals_at` (``ca``, ``sa``: cos and sin of ``angle``)."""
    if angle == 0.0:
        return geom[0, j, 0], geom[0, j, 1], geom[0, j, 2]
    return (
        ca * geom[1, j, 0] + sa * geom[2, j, 0] + geom[3, j, 0],
        ca * geom[1, j, 1] + sa * geom[2, j, 1] + geom[3, j, 1],
        ca * geom[1, j, 2] + sa * geom[2, j, 2] + geom[3, j, 2],
    )


@numba.njit(cache=True)
def normals_at_kernel(angle, geom, out):
    """(J, 3) normals with the gimballed arrays turned by ``angle`` into ``out``;
    ``geom`` = ``SolarArrays._geom`` (normals at 0, then the Rodrigues parts A, B, C)."""
    ca, sa = math.cos(angle), math.sin(angle)
    for j in range(out.shape[0]):
        out[j, 0], out[j, 1], out[j, 2] = _normal_at(geom, j, angle, ca, sa)


@numba.njit(cache=True)
def _lit_cos(n0, n1, n2, u):
    """``max(n . u, 0)``, at most 1 (two unit vectors' rounding can give 1 + 1e-16, which the
    cell model would refuse); NaN stays NaN, as np.maximum."""
    d = n0 * u[0] + n1 * u[1] + n2 * u[2]
    return 0.0 if d < 0.0 else (1.0 if d > 1.0 else d)


@numba.njit(cache=True)
def array_power_lf_kernel(h, aep, normals, u, out):
    """LF array powers ``H a_j e_j p_j max(0, n_j . u)`` (eq:power-solar-lf) into ``out``."""
    for j in range(out.shape[0]):
        out[j] = h * aep[j] * _lit_cos(normals[j, 0], normals[j, 1], normals[j, 2], u)


@numba.njit(cache=True)
def cell_constants_kernel(cell, g, c, t, o, age):
    """``(Iph, I0, a, status)`` of :func:`_cell_constants` for packed cell parameters ``cell``
    (layout ``CELL_*``); status STATUS_BAD_INPUT, STATUS_CELL_TEMPERATURE or
    STATUS_CELL_NO_DIODE (values 0) when the arguments or the temperature are out of domain."""
    if not (
        0.0 <= g < math.inf
        and -1.0 <= c <= 1.0
        and 0.0 < t < math.inf
        and 0.0 <= o <= 1.0
        and 0.0 <= age < math.inf
    ):
        return 0.0, 0.0, 0.0, STATUS_BAD_INPUT
    dt = t - cell[CELL_T_REF_K]
    isc = cell[CELL_ISC_REF_A] + cell[CELL_DISC_DT_A_K] * dt
    voc = cell[CELL_VOC_REF_V] + cell[CELL_DVOC_DT_V_K] * dt
    if isc <= 0.0 or voc <= 0.0:
        return 0.0, 0.0, 0.0, STATUS_CELL_TEMPERATURE
    a = cell[CELL_IDEALITY] * BOLTZMANN_J_K * t / ELEMENTARY_CHARGE_C
    rs, rsh = cell[CELL_RS_OHM], cell[CELL_RSH_OHM]
    # Reference-point conditions, subtracted: Isc = I0 (e^{Voc/a} - e^{Isc Rs/a}) + (Voc-Isc Rs)/Rsh
    i0 = (isc - (voc - isc * rs) / rsh) / (math.exp(voc / a) - math.exp(isc * rs / a))
    if not i0 > 0.0:
        return 0.0, 0.0, 0.0, STATUS_CELL_NO_DIODE
    iph_ref = i0 * math.expm1(voc / a) + voc / rsh
    light = (
        (g * (0.0 if 0.0 > c else c) / cell[CELL_G_REF_W_M2])
        * (1.0 - o)
        * (1.0 - cell[CELL_DEGRADATION_PER_YEAR]) ** (age / JULIAN_YEAR_S)
        * cell[CELL_ETA]
    )
    return iph_ref * light, i0, a, STATUS_OK


@numba.njit(cache=True)
def mpp_newton_kernel(iph, i0, a, rs, rsh):
    """Cell MPP ``(v, i)`` of :func:`_mpp_newton` ((nan, nan) if Newton does not converge)."""
    il = iph + i0
    vd = a * (wright_omega_kernel(1.0 + math.log(il / i0)) - 1.0)
    g = 1.0 / rsh
    for _ in range(20):
        e = i0 * math.exp(vd / a)
        i = il - e - vd * g
        di = -e / a - g
        d2i = -e / (a * a)
        v = vd - rs * i
        dv = 1.0 - rs * di
        dp = dv * i + v * di
        d2p = -rs * d2i * i + 2.0 * dv * di + v * d2i
        if not d2p < 0.0:
            break
        step = dp / d2p
        vd -= step
        if abs(step) < 1e-12 * a:
            e = i0 * math.exp(vd / a)
            i = il - e - vd * g
            return vd - rs * i, i
    return math.nan, math.nan


@numba.njit(cache=True)
def mppt_kernel(cell, g, c, t, o, age):
    """``(p_w, v_v, i_a, status)`` of :func:`mppt_fast` for packed cell parameters ``cell``.
    A dark array gives zeros; STATUS_MPP_NO_CONVERGENCE (zeros) asks for the scipy fallback."""
    iph, i0, a, status = cell_constants_kernel(cell, g, c, t, o, age)
    if status != STATUS_OK:
        return 0.0, 0.0, 0.0, status
    if iph <= 0.0:
        return 0.0, 0.0, 0.0, STATUS_OK
    v, i = mpp_newton_kernel(iph, i0, a, cell[CELL_RS_OHM], cell[CELL_RSH_OHM])
    if not (math.isfinite(v) and v > 0.0 and i > 0.0):
        return 0.0, 0.0, 0.0, STATUS_MPP_NO_CONVERGENCE
    ns, npar = cell[CELL_N_SERIES], cell[CELL_N_PARALLEL]
    return ns * npar * v * i, ns * v, npar * i, STATUS_OK


@numba.njit(cache=True)
def mppt_batch_kernel(
    cells, g, cos_theta, temperature_k, shading, age, p_out, v_out, i_out, status
):
    """:func:`mppt_kernel` over a leading axis: ``cells`` (N, CELL_N_PARAMS), ``cos_theta``,
    ``temperature_k``, ``shading`` (N,) at irradiance ``g`` and ``age``; writes (N,) outputs
    and returns the number of rows with a non-zero status."""
    bad = 0
    for j in range(cells.shape[0]):
        p, v, i, s = mppt_kernel(cells[j], g, cos_theta[j], temperature_k[j], shading[j], age)
        p_out[j], v_out[j], i_out[j], status[j] = p, v, i, s
        if s != STATUS_OK:
            bad += 1
    return bad


@numba.njit(cache=True)
def array_temperature_kernel(g, cos_theta, p_w, area_m2, absorptance, sigma_emittance, floor_k):
    """Radiative-equilibrium array temperature [K], ``T^4 = max(alpha H cos - P/A, 0) /
    (sigma eps)``, floored at ``floor_k`` (the truth's stand-in thermal model,
    sim.electrical; ``sigma_emittance`` is sigma times the array's emittance)."""
    absorbed = absorptance * g * cos_theta - p_w / area_m2
    t4 = (absorbed if (absorbed > 0.0 or absorbed != absorbed) else 0.0) / sigma_emittance
    t = math.sqrt(math.sqrt(t4))
    return t if (t > floor_k or t != t) else floor_k


@numba.njit(cache=True)
def solar_arrays_kernel(
    hf,
    g,
    angle,
    age,
    u,
    geom,
    apar,
    cells,
    thermal,
    p_out,
    v_out,
    i_out,
    temperature,
    cos_out,
    status,
):
    """The truth's arrays over one power step (sim.electrical.PowerSystem.arrays), in place.

    ``hf``: single-diode cells at MPPT (:func:`mppt_kernel`, row ``j`` of ``cells``) or the LF
    model; ``g`` irradiance, ``angle`` the wing gimbal angle, ``u`` the unit vector to the Sun
    (body), ``geom`` = ``SolarArrays._geom``; ``apar`` (5, J): rows a e p (LF), area, sigma times
    emittance, string loss, shading (combined shading and degradation); ``thermal``: absorptance,
    temperature floor [K], the LF reporting voltage [V]. Writes power, voltage, current per array
    (the string loss removes current, not voltage) and the new temperature (``temperature`` in:
    the cells' temperature over the step), and ``cos_out`` (max(n . u, 0)). A row whose MPP
    failed (``status[j]`` != 0) is left for the caller (power, voltage, current and temperature
    not written); returns the number of such rows."""
    ca, sa = math.cos(angle), math.sin(angle)
    absorptance, floor_k, v_lf = thermal[0], thermal[1], thermal[2]
    bad = 0
    for j in range(p_out.shape[0]):
        n0, n1, n2 = _normal_at(geom, j, angle, ca, sa)
        c = _lit_cos(n0, n1, n2, u)
        cos_out[j] = c
        keep = 1.0 - apar[3, j]
        status[j] = STATUS_OK
        if not hf:
            p = g * apar[0, j] * c * (1.0 - apar[4, j]) * keep
            p_out[j] = p
            v_out[j] = v_lf if p > 0.0 else 0.0
            i_out[j] = p / v_lf
        elif c <= 0.0:
            p_out[j] = 0.0
            i_out[j] = 0.0
            v_out[j] = 0.0
        else:
            p, v, i, s = mppt_kernel(cells[j], g, c, temperature[j], apar[4, j], age)
            if s != STATUS_OK:
                status[j] = s
                bad += 1
                continue
            p_out[j] = p * keep
            v_out[j] = v
            i_out[j] = i * keep
        temperature[j] = array_temperature_kernel(
            g, c, p_out[j], apar[1, j], absorptance, apar[2, j], floor_k
        )
    return bad


# --- bus --------------------------------------------------------------------------------------


@numba.njit(cache=True)
def converter_loss_kernel(p_out, cpar):
    """:func:`converter_loss_w` (``cpar`` = ``ConverterParams._kpar``)."""
    return (
        cpar[CONV_P_FIXED_LOSS_W]
        + (cpar[CONV_K_PROPORTIONAL] + cpar[CONV_K_CONDUCTION_PER_W] * p_out) * p_out
    )


@numba.njit(cache=True)
def converter_input_kernel(p_out, cpar):
    """:func:`converter_input_w`."""
    return p_out + converter_loss_kernel(p_out, cpar)


@numba.njit(cache=True)
def converter_output_kernel(p_in, cpar):
    """:func:`converter_output_w`: the exact inverse of the loss model (0 at or below P0)."""
    d = p_in - cpar[CONV_P_FIXED_LOSS_W]
    if d <= 0.0:
        return 0.0
    b = 1.0 + cpar[CONV_K_PROPORTIONAL]
    return 2.0 * d / (b + math.sqrt(b * b + 4.0 * cpar[CONV_K_CONDUCTION_PER_W] * d))


@numba.njit(cache=True)
def energy_wh_kernel(p_w, dt_s):
    """:func:`energy_wh`."""
    return p_w * dt_s / 3600.0


# --- battery ----------------------------------------------------------------------------------


@numba.njit(cache=True)
def _segment_kernel(x, s):
    # Tables are short (~13): a linear scan.
    k = 0
    n = s.shape[0] - 2
    while k < n and x > s[k + 1]:
        k += 1
    return k


@numba.njit(cache=True)
def ocv_kernel(soc, bpar, soc_tab, ocv_tab):
    """:func:`ocv_v` (``bpar, soc_tab, ocv_tab`` = ``BatteryParams.kernel_args``)."""
    s, o = soc_tab, ocv_tab
    k = _segment_kernel(soc, s)
    return bpar[BATT_N_SERIES] * (o[k] + (o[k + 1] - o[k]) * (soc - s[k]) / (s[k + 1] - s[k]))


@numba.njit(cache=True)
def ocv_batch_kernel(soc, bpar, soc_tab, ocv_tab, out):
    """:func:`ocv_kernel` over a leading axis."""
    for j in range(soc.shape[0]):
        out[j] = ocv_kernel(soc[j], bpar, soc_tab, ocv_tab)


@numba.njit(cache=True)
def polarization_decay_kernel(dt, tau):
    """:func:`polarization_decay`, ``exp(-dt/tau)`` (0 or 1 without RC pair)."""
    if tau > 0.0:
        return math.exp(-dt / tau)
    return 1.0 if dt == 0.0 else 0.0


@numba.njit(cache=True)
def step_mean_weight_kernel(dt, tau):
    """phi of :func:`_step_mean_weight`."""
    if dt == 0.0:
        return 1.0
    if tau <= 0.0:
        return 0.0
    x = dt / tau
    if x < 1e-8:  # series 1 - x/2 + x^2/6: exact to rounding here, and no 0/0 for tiny dt
        return 1.0 - 0.5 * x
    return -math.expm1(-x) / x


@numba.njit(cache=True)
def polarization_step_kernel(v1, i, dt, bpar):
    """:func:`polarization_step_v`."""
    a = polarization_decay_kernel(dt, bpar[BATT_TAU1_S])
    return v1 * a + i * bpar[BATT_R1_OHM] * (1.0 - a)


@numba.njit(cache=True)
def polarization_mean_kernel(v1, i, dt, bpar):
    """:func:`polarization_mean_v`."""
    phi = step_mean_weight_kernel(dt, bpar[BATT_TAU1_S])
    return i * bpar[BATT_R1_OHM] + (v1 - i * bpar[BATT_R1_OHM]) * phi


@numba.njit(cache=True)
def terminal_voltage_kernel(soc, i, v1, bpar, soc_tab, ocv_tab):
    """:func:`terminal_voltage_v`, ``OCV + I R0 + v1``."""
    return ocv_kernel(soc, bpar, soc_tab, ocv_tab) + i * bpar[BATT_R0_OHM] + v1


@numba.njit(cache=True)
def step_terminal_voltage_kernel(soc, i, dt, v1, bpar, soc_tab, ocv_tab):
    """:func:`step_terminal_voltage_v`, ``OCV + I R0 + mean v1``."""
    return (
        ocv_kernel(soc, bpar, soc_tab, ocv_tab)
        + i * bpar[BATT_R0_OHM]
        + polarization_mean_kernel(v1, i, dt, bpar)
    )


@numba.njit(cache=True)
def emf_and_resistance_kernel(soc, v1, dt, bpar, soc_tab, ocv_tab):
    """``(E, R)`` of :func:`_emf_and_resistance` (E not checked here)."""
    phi = step_mean_weight_kernel(dt, bpar[BATT_TAU1_S])
    e = ocv_kernel(soc, bpar, soc_tab, ocv_tab) + phi * v1
    return e, bpar[BATT_R0_OHM] + bpar[BATT_R1_OHM] * (1.0 - phi)


@numba.njit(cache=True)
def max_discharge_power_kernel(e, r):
    """``E^2/(4R)`` (inf for R = 0), :func:`max_discharge_power_w`."""
    return math.inf if r == 0.0 else e * e / (4.0 * r)


@numba.njit(cache=True)
def current_from_source_kernel(p, e, r, clip):
    """``(I, status)``: the root of ``(E + I R) I = P`` of :func:`current_for_power_a`."""
    disc = e * e + 4.0 * r * p
    if disc < 0.0:
        if not clip:
            return math.nan, STATUS_OVER_MAX_POWER
        return -e / (2.0 * r), STATUS_OK
    return 2.0 * p / (e + math.sqrt(disc)), STATUS_OK


@numba.njit(cache=True)
def current_for_power_kernel(p, soc, v1, dt, clip, bpar, soc_tab, ocv_tab):
    """``(I, status)`` of :func:`current_for_power_a` (STATUS_NO_SOURCE_VOLTAGE if E <= 0)."""
    e, r = emf_and_resistance_kernel(soc, v1, dt, bpar, soc_tab, ocv_tab)
    if not e > 0.0:
        return math.nan, STATUS_NO_SOURCE_VOLTAGE
    return current_from_source_kernel(p, e, r, clip)


@numba.njit(cache=True)
def current_for_power_batch_kernel(p, soc, v1, dt, clip, bpar, soc_tab, ocv_tab, out, status):
    """:func:`current_for_power_kernel` over a leading axis; returns the number of failed rows."""
    bad = 0
    for j in range(p.shape[0]):
        out[j], status[j] = current_for_power_kernel(
            p[j], soc[j], v1[j], dt, clip, bpar, soc_tab, ocv_tab
        )
        if status[j] != STATUS_OK:
            bad += 1
    return bad


@numba.njit(cache=True)
def clip_current_kernel(i, bpar):
    """:func:`clip_current_a`: ``min(max(i, -i_max_discharge), i_max_charge)``."""
    lo = -bpar[BATT_I_MAX_DISCHARGE_A]
    m = lo if lo > i else i
    hi = bpar[BATT_I_MAX_CHARGE_A]
    return hi if hi < m else m


@numba.njit(cache=True)
def _clip01(y):
    m = 0.0 if 0.0 > y else y  # = min(max(y, 0.0), 1.0) of Python, NaN included
    return 1.0 if 1.0 < m else m


@numba.njit(cache=True)
def stored_energy_kernel(soc, q, bpar, soc_tab, ocv_tab, cum):
    """:func:`stored_energy_wh` (``cum`` = ``BatteryParams._kcum``)."""
    s, o = soc_tab, ocv_tab
    k = _segment_kernel(soc, s)
    ox = o[k] + (o[k + 1] - o[k]) * (soc - s[k]) / (s[k + 1] - s[k])
    return q * bpar[BATT_N_SERIES] * (cum[k] + 0.5 * (o[k] + ox) * (soc - s[k]))


@numba.njit(cache=True)
def soc_step_lf_kernel(soc, e_net_wh, capacity_wh, bpar):
    """:func:`soc_step_lf` with E_max = ``capacity_wh``."""
    if e_net_wh > 0.0:
        dq = bpar[BATT_ETA_CHARGE] * e_net_wh / capacity_wh
    else:
        dq = e_net_wh / (bpar[BATT_ETA_DISCHARGE] * capacity_wh)
    return _clip01(soc + dq)


@numba.njit(cache=True)
def soc_step_hf_kernel(soc, i, dt, capacity_ah, eta):
    """:func:`soc_step_hf`."""
    if i > 0.0:
        i *= eta
    return _clip01(soc + i * dt / (3600.0 * capacity_ah))


@numba.njit(cache=True)
def soc_step_hf_batch_kernel(soc, i, dt, capacity_ah, eta, out):
    """:func:`soc_step_hf_kernel` over a leading axis (``capacity_ah`` (N,))."""
    for j in range(soc.shape[0]):
        out[j] = soc_step_hf_kernel(soc[j], i[j], dt, capacity_ah[j], eta)


@numba.njit(cache=True)
def capacity_wh_kernel(age, throughput_ah, bpar):
    """:func:`capacity_wh_at`, ``E0 (1 - f_year)^years (1 - f_efc)^EFC``."""
    efc = throughput_ah / (2.0 * bpar[BATT_CAPACITY_AH])
    return (
        bpar[BATT_CAPACITY_WH]
        * (1.0 - bpar[BATT_FADE_PER_YEAR]) ** (age / JULIAN_YEAR_S)
        * (1.0 - bpar[BATT_FADE_PER_EFC]) ** efc
    )


@numba.njit(cache=True)
def battery_step_kernel(
    p, soc, v1, throughput, capacity_scale, dt, age, hf, bpar, soc_tab, ocv_tab
):
    """One power step of one battery, the truth's (:func:`battery_step_batch`):
    ``(soc', v1', I, delivered_w, capacity_wh, terminal_v, status)``.

    ``p`` [W] the power asked of the battery (> 0 into it) on average over ``dt`` from SoC
    ``soc`` and polarisation ``v1`` (ignored, and 0 out, at low fidelity ``hf=False``: the
    instantaneous R0 model and the LF energy balance). On a non-zero status (an argument out of
    domain, as the checking wrappers would refuse it) nothing is computed."""
    nan = math.nan
    if not (
        math.isfinite(p)
        and 0.0 <= soc <= 1.0
        and 0.0 <= dt < math.inf
        and 0.0 <= age < math.inf
        and 0.0 <= throughput < math.inf
        and (math.isfinite(v1) or not hf)
    ):
        return soc, v1, nan, nan, nan, nan, STATUS_BAD_INPUT
    if not hf:
        v1 = 0.0
    cap_wh = capacity_wh_kernel(age, throughput, bpar) * capacity_scale
    if not 0.0 < cap_wh < math.inf:
        return soc, v1, nan, nan, nan, nan, STATUS_BAD_INPUT
    h = dt if hf else 0.0  # LF: instantaneous R0 model, no RC pair
    i, status = current_for_power_kernel(p, soc, v1, h, True, bpar, soc_tab, ocv_tab)
    if status != STATUS_OK:
        return soc, v1, nan, nan, nan, nan, status
    if not math.isfinite(i):
        return soc, v1, nan, nan, nan, nan, STATUS_BAD_INPUT
    i = clip_current_kernel(i, bpar)
    if (soc >= 1.0 and i > 0.0) or (soc <= 0.0 and i < 0.0):
        i = 0.0
    delivered = i * step_terminal_voltage_kernel(soc, i, h, v1, bpar, soc_tab, ocv_tab)
    if hf:
        cap_ah = cap_wh / bpar[BATT_NOMINAL_VOLTAGE_V]
        soc = soc_step_hf_kernel(soc, i, dt, cap_ah, bpar[BATT_COULOMBIC_EFFICIENCY])
        v1 = polarization_step_kernel(v1, i, dt, bpar)
    else:
        soc = soc_step_lf_kernel(soc, energy_wh_kernel(delivered, dt), cap_wh, bpar)
    v_term = terminal_voltage_kernel(soc, i, v1, bpar, soc_tab, ocv_tab)
    return soc, v1, i, delivered, cap_wh, v_term, STATUS_OK


@numba.njit(cache=True)
def battery_step_batch_kernel(
    p, soc, v1, throughput, capacity_scale, dt, age, hf, bpar, soc_tab, ocv_tab,
    soc_out, v1_out, i_out, delivered_out, capacity_out, voltage_out, status,
):  # fmt: skip
    """:func:`battery_step_kernel` over a leading axis; returns the number of failed rows."""
    bad = 0
    for j in range(p.shape[0]):
        r = battery_step_kernel(
            p[j], soc[j], v1[j], throughput[j], capacity_scale[j], dt, age, hf, bpar, soc_tab,
            ocv_tab,
        )  # fmt: skip
        soc_out[j], v1_out[j], i_out[j], delivered_out[j] = r[0], r[1], r[2], r[3]
        capacity_out[j], voltage_out[j], status[j] = r[4], r[5], r[6]
        if r[6] != STATUS_OK:
            bad += 1
    return bad


@numba.njit(cache=True)
def bus_step_kernel(
    array_power, converter_hf, cpar, ratings, loads_on, extra_load, dt, age, hf, bpar, soc_tab,
    ocv_tab, capacity_scale, voltage_offset, throughput, soc, v1, current, voltage, capacity,
):  # fmt: skip
    """The truth's bus and batteries over one power step (sim.electrical.PowerSystem.step).

    Bus input: the arrays' sum, through the converter (:func:`converter_output_kernel`) if
    ``converter_hf``; loads ``ratings . loads_on + extra_load``; each battery takes an equal
    share of the net power (:func:`battery_step_kernel`); its terminal voltage is offset by
    ``voltage_offset`` (a fault). In place on the per-battery arrays (``throughput``, ``soc``,
    ``v1``, ``current``, ``voltage``, ``capacity``). Returns ``(p_in, p_loads, shortfall,
    bus_voltage, status, k)``: on a non-zero status battery ``k`` (-1: the bus) was refused and
    the batteries from ``k`` on are untouched."""
    p_arrays = 0.0
    for j in range(array_power.shape[0]):
        p_arrays += array_power[j]
    if converter_hf:
        if not 0.0 <= p_arrays < math.inf:
            return math.nan, math.nan, math.nan, math.nan, STATUS_BAD_INPUT, -1
        p_in = converter_output_kernel(p_arrays, cpar)  # eq:power-net-hf, mu P*
    else:
        p_in = p_arrays
    p_loads = 0.0
    for c in range(ratings.shape[0]):
        p_loads += ratings[c] * loads_on[c]
    p_loads = p_loads + extra_load
    n = soc.shape[0]
    p_each = (p_in - p_loads) / n
    shortfall = 0.0
    for k in range(n):
        s_k, v_k, i, delivered, cap_wh, v_term, status = battery_step_kernel(
            p_each, soc[k], v1[k], throughput[k], capacity_scale[k], dt, age, hf, bpar, soc_tab,
            ocv_tab,
        )  # fmt: skip
        if status != STATUS_OK:
            return p_in, p_loads, shortfall, math.nan, status, k
        if p_each < 0.0:  # the part of the demand the battery could not meet
            x = -p_each + delivered
            shortfall += x if x > 0.0 else 0.0
        throughput[k] += abs(i) * dt / 3600.0
        soc[k] = s_k
        current[k] = i
        v1[k] = v_k
        voltage[k] = v_term + voltage_offset[k]
        capacity[k] = cap_wh
    total = 0.0
    for k in range(n):
        total += voltage[k]
    return p_in, p_loads, shortfall, total / n, STATUS_OK, -1

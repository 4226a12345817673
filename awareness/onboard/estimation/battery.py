"""Battery state of charge onboard: Coulomb counting with a current-sensor bias state, corrected
on the open-circuit-voltage curve, beside the energy-balance prediction (paper sec:power-storage).

:class:`CoulombCountingSoC` (the estimator, eq:power-charge-hf)
------------------------------------------------------------------
Per battery pack ``k`` (sensor ids ``battery_current_<k>``, ``battery_voltage_<k>``, k from 1) a
Kalman filter on ``x_k = [SoC, b, v1]``: ``b`` [A] the bias of the pack's current sensor
(telemetry sign: > 0 charging, as sim.models.power), ``v1`` [V] the voltage of the pack's R1 || C1
polarisation pair. The measured current is the propagation input, as a gyro's rate is in an
attitude filter (Crassidis & Junkins 2012, *Optimal Estimation of Dynamic Systems*, 2nd ed.,
sec. 7.2): a ``battery_current_<k>`` sample is held (zero-order hold) from its time to the next
sample, and between samples, with ``i = I_meas - b``,

    dSoC/dt = eta(i) i / (3600 Q),   db/dt = n_b,   v1' = a v1 + R1 (1 - a) i,  a = e^{-h/tau1},

eq:power-charge-hf with Q [Ah] the design's capacity (``BatteryParams.capacity_ah``, not the
truth's faded one) and eta the coulombic efficiency on charge (1 on discharge, Plett 2015,
*Battery Management Systems* vol. I, ch. 2), and the exact step of the pair
(``sim.models.power.polarization_step_v``). The current noise (1-sigma ``current_sigma_a`` per
sample of period ``current_period_s``, plus quantisation ``lsb^2/12``) enters as white noise of
density ``q_I = sigma^2 T`` [A^2 s] (one sample's variance over one period), the bias as a random
walk of density ``bias_walk_a_sqrt_s^2``. Discrete process noise: the SoC-bias block is the exact
integral (the gyro-bias form of Crassidis & Junkins sec. 7.2); the current noise held over the
step drives SoC and v1 together (``[g h, R1 (1 - a)]`` times a noise of variance ``q_I / h``),
which is why v1 is a state: with v1 as a known input driven by the measured current, that
correlation is lost and the filter was measured 20 % conservative in SoC variance (NEES Monte
Carlo, 4 x 100 runs). What remains (~10 %, tests/test_soc_estimator.py) is the held sample's
noise entering both the last step's SoC error and the voltage prediction through R0, a
correlation of process and measurement noise the filter ignores. The bias walk's coupling into
v1 (~1e-9 of the rest) is neglected. A current sample is an input, not a measurement: its
Innovation is accepted with an empty ``nu``.

Voltage update (``voltage_updates=True``): the EKF on the OCV curve that corrects the drift.
``battery_voltage_<k>`` is predicted by the first-order Thevenin pack of sim.models.power (OCV
table, R0, R1 || C1; ``V = OCV(SoC) + R0 i + v1``), ``H = [dOCV/dSoC, -R0, 1]`` (the OCV table is
piecewise linear: the slope is exact inside a segment). R is the sensor's ``m.cov``, plus
quantisation, plus the held current sample's noise through R0 (``R0^2 sigma_I^2``: 7.6 mV for the
default pack and telemetry, as much as the voltage noise), plus the model error that grows with
the current, ``(resistance_rel_sigma (R0 |i| + |v1|))^2`` (the IR drops known to a fraction, e.g.
a resistance that changes with temperature and age) and ``ocv_sigma_v^2``. A voltage sample
within ``voltage_period_s`` of the last used one of its pack is rejected as ``"unused"``
(decimation: the model error is correlated in time, and each update costs tens of
microseconds). The update is core's ``kalman_update`` (gate, Joseph form).

SoC limits: the mean is kept in [0, 1] by estimate projection (Simon 2010, "Kalman filtering
with state constraints: a survey of linear and nonlinear algorithms", IET Control Theory Appl.
4(8), the estimate-projection method): a SoC beyond a bound is moved onto it and the other states by ``P_xz / P_zz``
times the same move (the P^-1-weighted nearest point on the bound); the covariance is left as it
is (conservative); ``at_limit`` says per pack whether the last step was projected. A bound so
reached is information (a full pack's bias shows as SoC pushed beyond 1), as it should be.

Why no filterpy here: the current runs at 1 Hz per pack (86 400 samples a day); the 3x3
propagation in plain floats costs about a microsecond, filterpy's ``KalmanFilter.predict`` tens
of microseconds in numpy. The (decimated) voltage update uses core's ``kalman_update``.

:func:`energy_balance_soc` (the prediction, eq:power-charge-lf)
---------------------------------------------------------------
A pure function of predicted generation and loads: the net power (eq:power-net-lf) shared
equally by the packs (as the truth's bus does, sim.electrical), its energy over the step
(eq:power-net-energy-lf, ``sim.models.power.energy_wh``) and the LF SoC step with the charge
and discharge efficiencies (``sim.models.power.soc_step_lf``). The estimator carries it beside
the Coulomb count: :meth:`CoulombCountingSoC.set_power_prediction` sets the predicted bus input
``p_gen_w`` (the arrays' power after the converter, mu P*_solar of eq:power-net-hf) and the loads
``p_load_w`` from the filter's time on, and :attr:`CoulombCountingSoC.energy_balance_soc` is
the open-loop prediction at the filter's time, started at the initial SoC (or re-anchored to
the Coulomb count). Power is constant between calls, so it is evaluated lazily as one step.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from awareness.onboard.estimation.core import (
    DEFAULT_GATE_PROBABILITY,
    SILENT_AFTER_PERIODS,
    Estimator,
    EstimatorInputError,
    Innovation,
    readonly,
)
from sim.models import power as P
from sim.models.power import BatteryParams

__all__ = ["CoulombCountingSoC", "energy_balance_soc"]

_EMPTY_NU = readonly(np.zeros(0))
_EMPTY_S = readonly(np.zeros((0, 0)))
_CURRENT, _VOLTAGE = 0, 1
_OCV_STEP = 1e-6  # central difference of the piecewise-linear OCV [SoC]
_V1_VAR_FLOOR = 1e-12  # [V^2] (1 uV): keeps P positive definite for a pack without RC pair


def _number(name: str, v: Any, lo: float = -math.inf, hi: float = math.inf, open_lo=False):
    """``v`` as a float in [lo, hi] (``(lo, hi]`` with ``open_lo``), else EstimatorInputError
    naming ``name``."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise EstimatorInputError(f"{name}: must be a number, got {v!r}") from None
    if not (math.isfinite(x) and lo <= x <= hi) or (open_lo and x == lo):
        raise EstimatorInputError(
            f"{name}: must be finite and in {'(' if open_lo else '['}{lo}, {hi}], got {v!r}"
        )
    return x


def _count(name: str, v: Any) -> int:
    """``v`` as an integer >= 1, else EstimatorInputError naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
        raise EstimatorInputError(f"{name}: must be an integer >= 1, got {v!r}")
    return int(v)


def energy_balance_soc(
    soc: float,
    p_gen_w: float,
    p_load_w: float,
    dt_s: float,
    battery: BatteryParams,
    n_packs: int = 1,
    capacity_wh: float | None = None,
) -> float:
    """One pack's SoC after ``dt_s`` [s] of constant predicted generation ``p_gen_w`` and loads
    ``p_load_w`` [W], the net power shared equally by ``n_packs``: eq:power-net-lf,
    eq:power-net-energy-lf and eq:power-charge-lf,
    ``dQ = e+ E_net / E_max`` (E_net > 0) or ``E_net / (e- E_max)``, clipped to [0, 1].

    ``capacity_wh`` is E_max (default ``battery.capacity_wh``, the paper's constant hat-E_max).
    Raises EstimatorInputError naming the argument."""
    soc = _number("soc", soc, 0.0, 1.0)
    p_gen = _number("p_gen_w", p_gen_w, 0.0)
    p_load = _number("p_load_w", p_load_w, 0.0)
    dt = _number("dt_s", dt_s, 0.0)
    n = _count("n_packs", n_packs)
    if capacity_wh is not None:
        capacity_wh = _number("capacity_wh", capacity_wh, 0.0, open_lo=True)
    e_net_wh = P.energy_wh((p_gen - p_load) / n, dt)
    return P.soc_step_lf(soc, e_net_wh, battery, capacity_wh)


class _Pack:
    """One pack's filter: mean ``z, b, v`` (SoC, bias [A], polarisation [V]), the upper triangle
    of the covariance ``pij``, the held current ``u`` [A] and the last voltage update's time."""

    __slots__ = (
        "at_limit", "b", "p00", "p01", "p02", "p11", "p12", "p22", "t_current", "t_voltage", "u",
        "v", "z",
    )  # fmt: skip

    def __init__(self, z: float, var_z: float, var_b: float, var_v: float) -> None:
        self.z = z
        self.b = self.v = self.u = 0.0
        self.p00, self.p11, self.p22 = var_z, var_b, var_v
        self.p01 = self.p02 = self.p12 = 0.0
        self.t_voltage = -math.inf
        self.t_current = math.nan  # no current sample yet: the 0 A held from the start
        self.at_limit = False

    def mean(self) -> list[float]:
        return [self.z, self.b, self.v]

    def cov(self) -> list[list[float]]:
        return [
            [self.p00, self.p01, self.p02],
            [self.p01, self.p11, self.p12],
            [self.p02, self.p12, self.p22],
        ]

    def set(self, x, Pm) -> None:
        self.z, self.b, self.v = float(x[0]), float(x[1]), float(x[2])
        self.p00, self.p01, self.p02 = float(Pm[0, 0]), float(Pm[0, 1]), float(Pm[0, 2])
        self.p11, self.p12, self.p22 = float(Pm[1, 1]), float(Pm[1, 2]), float(Pm[2, 2])

    def project(self) -> None:
        """Estimate projection of the mean onto 0 <= SoC <= 1 (module docstring)."""
        zc = 0.0 if self.z < 0.0 else 1.0 if self.z > 1.0 else self.z
        self.at_limit = zc != self.z
        if self.at_limit:
            d = (zc - self.z) / self.p00
            self.b += self.p01 * d
            self.v += self.p02 * d
            self.z = zc


class CoulombCountingSoC(Estimator):
    """Coulomb counting of ``n_packs`` identical packs with a current-bias state each, corrected
    on the OCV curve (module docstring). State ``[soc_1, bias_1_a, polarization_1_v, soc_2,
    ...]``, one 3x3 block per pack (the packs' errors are independent).

    ``battery``: the design's pack (``design.battery``); ``soc0``: initial SoC, one for all
    packs or one per pack, 1-sigma ``sigma_soc0``; initial bias 0 with 1-sigma
    ``sigma_bias0_a``; initial polarisation 0 (a pack at rest) with 1-sigma
    ``polarization_sigma0_v``. ``current_sigma_a``, ``current_period_s``, ``current_lsb_a``: the current
    telemetry (white noise per sample, period, quantisation step); ``voltage_lsb_v`` the voltage
    quantisation (its noise is the measurement's ``cov``). ``max_current_a``: a current reading
    of larger magnitude is implausible and rejected as ``"gated"`` (default twice the pack's
    largest current limit). ``capacity_ah``: overrides ``battery.capacity_ah`` (e.g. a faded
    capacity from a health estimate). The other arguments tune the voltage update (module
    docstring). Until a pack's first current sample the held current is 0 A; a current that
    stops coming is held (zero-order hold), and once it is older than
    core.SILENT_AFTER_PERIODS sample periods the held value is no longer trusted: the
    unknown current (1-sigma ``silent_current_sigma_a``, default ``max_current_a / 2``; 0 turns
    it off; a constant error over the silence) grows the
    SoC variance by ``(g sigma tau)^2`` over the silence ``tau`` (``g`` = 1 / (3600 capacity)).
    Bad arguments raise
    EstimatorInputError naming the field.
    """

    def __init__(
        self,
        battery: BatteryParams,
        n_packs: int,
        t0_s: float,
        soc0: float | Sequence[float],
        *,
        current_sigma_a: float,
        current_period_s: float = 1.0,
        current_lsb_a: float = 0.0,
        voltage_lsb_v: float = 0.0,
        sigma_soc0: float = 0.05,
        sigma_bias0_a: float = 0.05,
        bias_walk_a_sqrt_s: float = 1e-6,
        voltage_updates: bool = True,
        voltage_period_s: float = 10.0,
        resistance_rel_sigma: float = 0.1,
        ocv_sigma_v: float = 0.0,
        polarization_sigma0_v: float = 0.05,
        max_current_a: float | None = None,
        silent_current_sigma_a: float | None = None,
        capacity_ah: float | None = None,
        gate_probability: float | None = DEFAULT_GATE_PROBABILITY,
        name: str = "battery_soc",
    ) -> None:
        super().__init__(name, t0_s, gate_probability)
        if not isinstance(battery, BatteryParams):
            raise EstimatorInputError(f"{name}.battery: must be a BatteryParams, got {battery!r}")
        n = _count(f"{name}.n_packs", n_packs)
        z0 = np.atleast_1d(np.asarray(soc0, dtype=float)) if _is_numeric(soc0) else None
        if z0 is None or z0.ndim != 1 or z0.size not in (1, n):
            raise EstimatorInputError(
                f"{name}.soc0: must be one number or {n} numbers in [0, 1], got {soc0!r}"
            )
        z0 = [_number(f"{name}.soc0", z, 0.0, 1.0) for z in np.broadcast_to(z0, (n,))]

        def pos(field: str, v, open_lo: bool = False) -> float:
            return _number(f"{name}.{field}", v, 0.0, open_lo=open_lo)

        sig_i = pos("current_sigma_a", current_sigma_a)
        period = pos("current_period_s", current_period_s, True)
        lsb_i = pos("current_lsb_a", current_lsb_a)
        self._var_i = sig_i * sig_i + lsb_i * lsb_i / 12.0  # one sample's variance [A^2]
        self._q_i = self._var_i * period  # white-noise density [A^2 s]
        self._q_b = pos("bias_walk_a_sqrt_s", bias_walk_a_sqrt_s) ** 2  # [A^2/s]
        lsb_v = pos("voltage_lsb_v", voltage_lsb_v)
        # R's constant part: quantisation, OCV table error, the held current's noise in R0 i
        self._var_v_fixed = (
            lsb_v * lsb_v / 12.0
            + pos("ocv_sigma_v", ocv_sigma_v) ** 2
            + battery.r_int_ohm**2 * self._var_i
        )
        self._rel_r = pos("resistance_rel_sigma", resistance_rel_sigma)
        self.voltage_updates = bool(voltage_updates)
        self.voltage_period_s = pos("voltage_period_s", voltage_period_s)
        i_lim = 2.0 * max(battery.i_max_charge_a, battery.i_max_discharge_a)
        self._max_i = pos("max_current_a", i_lim if max_current_a is None else max_current_a, True)
        q_ah = battery.capacity_ah if capacity_ah is None else capacity_ah
        self.capacity_ah = pos("capacity_ah", q_ah, True)
        self._c = 1.0 / (3600.0 * self.capacity_ah)  # dSoC per A s
        self._silence_s = SILENT_AFTER_PERIODS * period
        s = 0.5 * self._max_i if silent_current_sigma_a is None else silent_current_sigma_a
        self._silent_sigma_a = pos("silent_current_sigma_a", s)
        self._eta = battery.coulombic_efficiency
        self._r0, self._r1, self._tau = battery.r_int_ohm, battery.r1_ohm, battery.tau1_s
        self._kargs = battery.kernel_args
        self.battery = battery
        var_z = pos("sigma_soc0", sigma_soc0, True) ** 2
        var_b = pos("sigma_bias0_a", sigma_bias0_a, True) ** 2
        var_v = pos("polarization_sigma0_v", polarization_sigma0_v, True) ** 2
        self._packs = [_Pack(z, var_z, var_b, var_v) for z in z0]
        self.labels = tuple(
            lab
            for k in range(1, n + 1)
            for lab in (f"soc_{k}", f"bias_{k}_a", f"polarization_{k}_v")
        )
        rows = np.arange(3 * n).reshape(n, 3, 1)
        self._block_flat = (rows * 3 * n + rows.transpose(0, 2, 1)).ravel()
        self._routes = {
            f"battery_{kind}_{k + 1}": (code, k)
            for k in range(n)
            for kind, code in (("current", _CURRENT), ("voltage", _VOLTAGE))
        }
        self._decimated_text: tuple[float, str] | None = None  # _decimated_detail's
        # The energy-balance prediction: SoC per pack at time _eb_t, powers from then on.
        self._eb_soc, self._eb_t, self._eb_p = list(z0), self.t_s, (0.0, 0.0)

    @classmethod
    def from_design(
        cls, design: Any, sensors: Any, t0_s: float, soc0: float | Sequence[float], **kwargs
    ) -> CoulombCountingSoC:
        """From the spacecraft as designed (``design.battery``, ``design.battery_count``:
        sim.models.design.SpacecraftDesign) and the telemetry figures ``sensors`` (anything
        with ``battery_current.sigma``, ``.period_s``, ``.lsb`` and ``battery_voltage.lsb``, e.g.
        sim.sensors.config.SensorsConfig, read by attribute only; the voltage noise comes with
        each Measurement's ``cov``). ``kwargs``: the tuning arguments of the constructor."""

        def get(path: str) -> Any:
            obj = sensors
            for part in path.split("."):
                if not hasattr(obj, part):
                    raise EstimatorInputError(f"sensors.{path}: missing")
                obj = getattr(obj, part)
            return obj

        for field in ("battery", "battery_count"):
            if not hasattr(design, field):
                raise EstimatorInputError(f"design.{field}: missing")
        n = design.battery_count
        if hasattr(sensors, "battery_count") and sensors.battery_count != n:
            raise EstimatorInputError(
                f"sensors.battery_count: {sensors.battery_count!r} differs from "
                f"design.battery_count {n!r}"
            )
        return cls(
            design.battery,
            n,
            t0_s,
            soc0,
            current_sigma_a=get("battery_current.sigma"),
            current_period_s=get("battery_current.period_s"),
            current_lsb_a=get("battery_current.lsb"),
            voltage_lsb_v=get("battery_voltage.lsb"),
            **kwargs,
        )

    # --- accessors --------------------------------------------------------------------------

    @property
    def n_packs(self) -> int:
        return len(self._packs)

    @property
    def soc(self) -> np.ndarray:
        """SoC of each pack (in [0, 1] by the projection)."""
        return np.array([p.z for p in self._packs])

    @property
    def soc_sigma(self) -> np.ndarray:
        """1-sigma of each pack's SoC."""
        return np.sqrt([p.p00 for p in self._packs])

    @property
    def mean_soc(self) -> float:
        """Mean SoC of the packs (what the executive's RECHARGE decision reads)."""
        return float(sum(p.z for p in self._packs) / len(self._packs))

    @property
    def mean_soc_sigma(self) -> float:
        """1-sigma of :attr:`mean_soc` (the packs' errors independent: no cross terms)."""
        return math.sqrt(sum(p.p00 for p in self._packs)) / len(self._packs)

    @property
    def bias_a(self) -> np.ndarray:
        """Current-sensor bias estimate of each pack [A]."""
        return np.array([p.b for p in self._packs])

    @property
    def polarization_v(self) -> np.ndarray:
        """Polarisation voltage estimate of each pack's R1 || C1 pair [V]."""
        return np.array([p.v for p in self._packs])

    @property
    def at_limit(self) -> tuple[bool, ...]:
        """Per pack: the last propagation or update put the SoC beyond 0 or 1 and it was
        projected onto the bound."""
        return tuple(p.at_limit for p in self._packs)

    # --- the energy-balance prediction ------------------------------------------------------

    @property
    def energy_balance_soc(self) -> np.ndarray:
        """The LF energy-balance prediction of each pack's SoC at the filter's time
        (:func:`energy_balance_soc` from the last :meth:`set_power_prediction`)."""
        gen, load = self._eb_p
        dt = self.t_s - self._eb_t
        n, b = len(self._packs), self.battery
        cap_wh = self.capacity_ah * b.nominal_voltage_v
        return np.array([energy_balance_soc(s, gen, load, dt, b, n, cap_wh) for s in self._eb_soc])

    def set_power_prediction(self, p_gen_w: float, p_load_w: float, reanchor: bool = False) -> None:
        """From the filter's time on, predict with bus input ``p_gen_w`` (arrays after the
        converter) and loads ``p_load_w`` [W]; ``reanchor``: restart the prediction from the
        Coulomb-counting SoC. Until the first call both powers are 0 (the prediction holds)."""
        gen = _number(f"{self.name}.p_gen_w", p_gen_w, 0.0)
        load = _number(f"{self.name}.p_load_w", p_load_w, 0.0)
        soc = self.soc if reanchor else self.energy_balance_soc
        self._eb_soc, self._eb_t, self._eb_p = soc.tolist(), self.t_s, (gen, load)

    # --- the Estimator hooks ----------------------------------------------------------------

    def _propagate(self, t_s: float, u=None) -> None:
        h = t_s - self.t_s
        a = P.polarization_decay_kernel(h, self._tau)
        w = self._r1 * (1.0 - a)  # dv1'/di
        qi, qb = self._q_i, self._q_b * h
        q22 = w * w * qi / h
        for p in self._packs:
            i = p.u - p.b
            g = self._c * (self._eta if i > 0.0 else 1.0)  # dSoC/d(charge) [1/(A s)]
            if p.t_current == p.t_current:  # a current has come: is it silent? (class docstring)
                t_silent = p.t_current + self._silence_s
                s0, s1 = max(self.t_s - t_silent, 0.0), max(t_s - t_silent, 0.0)
                if s1 > 0.0:
                    gs = self._c * self._silent_sigma_a
                    p.p00 += gs * gs * (s1 * s1 - s0 * s0)
            f = -g * h  # dSoC'/db
            p.z += g * i * h
            p.v = a * p.v + w * i
            # P' = F P F^T + Q, F = [[1, f, 0], [0, 1, 0], [0, -w, a]], from the old P:
            t01, t02 = p.p01 + f * p.p11, p.p02 + f * p.p12  # (F P)[0, 1:]
            p.p00 += f * (p.p01 + t01) + g * g * (qi * h + qb * h * h / 3.0)
            p.p02 = -w * t01 + a * t02 + g * w * qi
            p22 = w * (w * p.p11 - 2.0 * a * p.p12) + a * a * p.p22 + q22
            p.p22 = p22 if p22 > _V1_VAR_FLOOR else _V1_VAR_FLOOR  # R1 = 0: v1 stays 0, P SPD
            p.p12 = -w * p.p11 + a * p.p12
            p.p01 = t01 - 0.5 * g * qb * h
            p.p11 += qb
            p.project()

    def _update(self, m) -> Innovation:
        route = self._routes.get(m.sensor_id)
        if route is None:
            return self.reject(m, "unused", "not a battery current or voltage of this estimator")
        shape = m.value.shape if type(m.value) is np.ndarray else np.shape(m.value)
        if shape != (1,):
            return self.reject(m, "shape", f"value of shape {shape}, expected (1,)")
        code, k = route
        p, y = self._packs[k], float(m.value[0])
        if code == _CURRENT:
            if abs(y) > self._max_i:
                return self.reject(m, "gated", f"implausible current {y} A (|I| > {self._max_i})")
            p.u = y
            p.t_current = float(m.t_s)
            return Innovation(float(m.t_s), m.sensor_id, self.name, True, nu=_EMPTY_NU, S=_EMPTY_S)
        if not self.voltage_updates:
            return self.reject(m, "unused", "voltage updates are off")
        if m.t_s - p.t_voltage < self.voltage_period_s:
            return self.reject(m, "unused", self._decimated_detail())
        bpar, soc_tab, ocv_tab = self._kargs
        ocv = P.ocv_kernel(p.z, bpar, soc_tab, ocv_tab)
        slope = (
            P.ocv_kernel(p.z + _OCV_STEP, bpar, soc_tab, ocv_tab)
            - P.ocv_kernel(p.z - _OCV_STEP, bpar, soc_tab, ocv_tab)
        ) / (2.0 * _OCV_STEP)
        ir0 = self._r0 * (p.u - p.b)
        model = self._rel_r * (abs(ir0) + abs(p.v))
        x = np.array(p.mean())
        rec, dx, P_new = self.kalman_update(
            m,
            np.array(p.cov()),
            np.array([y - (ocv + ir0 + p.v)]),
            np.array([[slope, -self._r0, 1.0]]),
            np.array([[float(m.cov[0, 0]) + self._var_v_fixed + model * model]]),
        )
        if dx is not None:
            p.set(x + dx, P_new)
            p.t_voltage = float(m.t_s)
            p.project()
        return rec

    def _decimated_detail(self) -> str:
        """The detail of a voltage sample rejected as decimated (nine in ten of them: the
        sentence is made once per ``voltage_period_s``, not once a sample)."""
        period = self.voltage_period_s
        cached = self._decimated_text
        if cached is None or cached[0] != period:
            cached = self._decimated_text = (period, f"decimated (one every {period} s)")
        return cached[1]

    def _mean(self) -> np.ndarray:
        return np.array([v for p in self._packs for v in (p.z, p.b, p.v)])

    def _cov(self) -> np.ndarray:
        # One fancy-index write of every pack's 3x3 block (the snapshot is taken on every
        # predict, so at 1 Hz: a loop of slice writes costs twice as much).
        out = np.zeros((3 * len(self._packs),) * 2)
        out.flat[self._block_flat] = [
            x
            for p in self._packs
            for x in (p.p00, p.p01, p.p02, p.p01, p.p11, p.p12, p.p02, p.p12, p.p22)
        ]
        return out

    def _copy(self) -> CoulombCountingSoC:
        c = copy.copy(self)
        c._packs = [copy.copy(p) for p in self._packs]
        c._eb_soc = list(self._eb_soc)
        c.innovations = []
        c._last_t_by_sensor = dict(self._last_t_by_sensor)
        c._gates = dict(self._gates)
        return c


def _is_numeric(v: Any) -> bool:
    try:
        np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return False
    return True

"""A check no filter makes: each reaction wheel's speed change against its commanded torque.

Between two tachometer samples ``t_a < t_b`` of wheel ``j``, the wheel's axial dynamics
(relative to the body: the body's own angular acceleration, some 1e-4 of the wheel's for these
inertias, is neglected) predict

    Omega_b - Omega_a = (1 / J) * integral of (tau_cmd(t) - c Omega) dt

(the friction integral by the trapezoid rule on the two measured speeds)
with ``tau_cmd`` the commanded motor torque clipped to the design's limit and ``c`` the design's
viscous friction (sim.actuators.ReactionWheels is the truth's model; the onboard holds only the
design figures). A scalar Kalman filter of the wheel's speed on this model (process noise
:data:`Q_REL` of the tachometer's variance per second: the motor delivers its command to the
quantisation of its driver) gives white innovations of variance ``P- + sigma_tach^2``: the
whitened innovation is nominally N(0, 1) and independent from sample to sample (the plain
difference of two readings would share a sample with the next, correlation -1/2, and fatten
a windowed chi-square's tail).

A failed wheel (no torque) makes the residual ``-tau dt / J``: large at once, the windowed
chi-square's; extra friction ``c'`` makes it ``-c' Omega dt / J``: small and persistent, the
CUSUM's, proportional to speed. Which of the two: a least-squares fit of the residual on both
regressors, ``r = a (-impulse / J) + c' (-Omega dt / J)`` (with forgetting, about the last
1000 samples): ``a`` near 1 is a wheel that delivers no torque (:attr:`WheelCheck.failed`),
``c'`` the extra friction (:attr:`WheelCheck.friction`).
"""

from __future__ import annotations

import math
from collections import deque

#: How near the speed limit [rad/s] the check stops (the limit's back-EMF cut-off).
SPEED_LIMIT_MARGIN_RAD_S = 1.0
#: The speed filter's process noise, a fraction of the tachometer's variance per second.
Q_REL = 0.01


class WheelCheck:
    """The speed-against-torque check of one wheel (module docstring)."""

    def __init__(
        self,
        inertia_kg_m2: float,
        max_torque_nm: float,
        friction_nm_s: float,
        sigma_rad_s: float,
        max_speed_rad_s: float = math.inf,
    ) -> None:
        self.J = float(inertia_kg_m2)
        self.max_torque = float(max_torque_nm)
        self.c = float(friction_nm_s)
        #: within SPEED_LIMIT_MARGIN_RAD_S of this the motor refuses torque that would spin
        #: the wheel faster (back-EMF, sim.models.attitude.wheel_torque_kernel): there the
        #: check cannot tell a refused torque from a failed wheel and says nothing
        self.max_speed = float(max_speed_rad_s)
        self.r_var = float(sigma_rad_s) ** 2
        self.q = Q_REL * self.r_var
        self.sigma_r = math.sqrt(2.0) * float(sigma_rad_s)  # scale of the fit's residual
        self._last: tuple[float, float] | None = None  # (t, filtered speed) of the last sample
        self._P = self.r_var
        self._z = math.nan  # the last reading (the fault fit's two-sample difference)
        self._torques: deque[tuple[float, float]] = deque(maxlen=64)  # (t_from, tau)
        # least squares of r on (phi_a, phi_c): the normal equations' sums
        self._saa = self._sac = self._scc = self._sar = self._scr = 0.0

    def command(self, t_s: float, tau_nm: float) -> None:
        """The torque commanded at ``t_s`` (held until the next command)."""
        tau = max(-self.max_torque, min(self.max_torque, float(tau_nm)))
        if math.isfinite(tau):
            self._torques.append((float(t_s), tau))

    def _impulse(self, t_a: float, t_b: float) -> float:
        """The integral of the commanded torque over ``[t_a, t_b]``."""
        total, tau_prev, t_prev = 0.0, 0.0, t_a
        for t, tau in self._torques:
            if t <= t_a:
                tau_prev = tau
                continue
            if t >= t_b:
                break
            total += tau_prev * (t - t_prev)
            tau_prev, t_prev = tau, t
        return total + tau_prev * (t_b - t_prev)

    def sample(self, t_s: float, speed_rad_s: float) -> float | None:
        """A tachometer reading: the whitened innovation of the speed filter (None for the
        first, or after a gap of more than 5 s, or a non-finite reading: the filter restarts)."""
        if not math.isfinite(speed_rad_s):
            return None
        z = float(speed_rad_s)
        last = self._last
        if last is None or not 0.0 < t_s - last[0] <= 5.0:
            self._last, self._P, self._z = (float(t_s), z), self.r_var, z
            return None
        t_a, w_a = last
        dt = t_s - t_a
        if max(abs(w_a), abs(z)) >= self.max_speed - SPEED_LIMIT_MARGIN_RAD_S:
            self._last, self._P, self._z = (float(t_s), z), self.r_var, z  # restart past it
            return None
        impulse = self._impulse(t_a, t_s)
        torques = self._torques  # keep the command in force at t_s and the ones after it
        while len(torques) > 1 and torques[1][0] <= t_s:
            torques.popleft()
        # friction over the step on the predicted mean speed (trapezoid, solved for it)
        g = self.c * dt / self.J
        w_pred = (w_a * (1.0 - 0.5 * g) + impulse / self.J) / (1.0 + 0.5 * g)
        P = self._P + self.q * dt
        S = P + self.r_var
        r = z - w_pred
        K = P / S
        self._last = (float(t_s), w_pred + K * r)
        self._P = (1.0 - K) * P
        # the fault fit: the two-sample difference against the model (not the filter's
        # innovation, which a persistent shift amplifies by 1/K)
        z_a, self._z = self._z, z
        pa = -impulse / self.J
        pc = -0.5 * (z_a + z) * dt / self.J
        d = (z - z_a) + pa + self.c * 0.5 * (z_a + z) * dt / self.J
        f = 0.999  # forgetting: about the last 1000 samples
        self._saa = f * self._saa + pa * pa
        self._sac = f * self._sac + pa * pc
        self._scc = f * self._scc + pc * pc
        self._sar = f * self._sar + pa * d
        self._scr = f * self._scr + pc * d
        return r / math.sqrt(S)

    def _fit(self) -> tuple[float, float, float, float]:
        """``(a, c', sigma_a, sigma_c')`` of the two-regressor fit (module docstring); a
        regressor that has not varied gets its one-regressor estimate and the other inf."""
        det = self._saa * self._scc - self._sac * self._sac
        s2 = self.sigma_r * self.sigma_r
        if det > 1e-12 * max(self._saa * self._scc, 1e-300):
            a = (self._scc * self._sar - self._sac * self._scr) / det
            c = (self._saa * self._scr - self._sac * self._sar) / det
            return a, c, math.sqrt(s2 * self._scc / det), math.sqrt(s2 * self._saa / det)
        a = self._sar / self._saa if self._saa > 0 else 0.0
        c = self._scr / self._scc if self._scc > 0 else 0.0
        return a, c, math.inf, math.inf

    def restart_fit(self) -> None:
        """Forget the fit's history (at a wheel's first alarm: the fit then reads the fault's
        samples alone, not a mix with the nominal ones before it)."""
        self._saa = self._sac = self._scc = self._sar = self._scr = 0.0

    @property
    def failed(self) -> bool:
        """Whether the fit says the wheel delivers less than half its commanded torque."""
        a, _, sa, _ = self._fit()
        return a > 0.3 and sa < 0.15

    def fault_class(self) -> str:
        """What the fit says the wheel has now: ``"failure"`` (:attr:`failed`) or
        ``"friction"`` (an alarm's detail)."""
        return "failure" if self.failed else "friction"

    @property
    def friction(self) -> tuple[float, float]:
        """The extra viscous friction's least-squares estimate and 1-sigma [N m s/rad]
        (0 and inf before the wheel has turned)."""
        _, c, _, sc = self._fit()
        return (0.0, math.inf) if self._scc <= 0.0 else (c, sc)


__all__ = ["WheelCheck"]

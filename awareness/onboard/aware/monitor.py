"""The detector bank: every test of the onboard awareness, its threshold from one false-alarm rate.

:class:`Monitor` holds one detector per test (awareness.onboard.detection.statistics: CUSUM for
small persistent shifts, a windowed chi-square for large ones, a marginal chi-square for a
fault parameter against nominal), all thresholds from one
:class:`~awareness.onboard.detection.statistics.FalseAlarmBudget` (the ``[awareness]``
``false_alarm_rate_per_h`` shared equally among the tests). Streams are fed whitened:

* an innovation ``nu`` with covariance ``S`` (a filter's Innovation record) is whitened
  component by component (``L^-1 nu``, ``S = L L^T``): a two-sided CUSUM per component with
  reference ``k = 0.5`` (tuned to a shift of one sigma: Page's rule ``k = delta / 2``), and a
  chi-square over the last :data:`WINDOW` NIS values;
* a fault parameter's estimate less its nominal value, with its covariance: a marginal test;
* a scalar residual of a check no filter makes (a wheel's speed change against its commanded
  torque): a CUSUM and a windowed chi-square.

Blanking: during an expected transient (the caller says when: commanded slews, burns, mode
changes, downlink start) the detectors hold their statistics (Cusum.update(blank=True)), so an
expected transient is not a false alarm; a fault that starts inside one is seen after it.

Every alarm is an :class:`Alarm` (time, test, stream, statistic, threshold, suspected
component); the detector is then reset so that a persistent fault alarms again later rather
than once. For re-thresholding without re-simulating (a campaign's ROC curve) the bank also
keeps, per test and per :data:`STAT_PERIOD_S`, the largest value the statistic reached
(:meth:`Monitor.statistics`).
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from awareness.onboard.detection.statistics import (
    Cusum,
    FalseAlarmBudget,
    MarginalTest,
    TestSpec,
    WindowChi2,
    whiten_small,
)

#: The CUSUM's reference value: half the shift it is tuned to, one sigma (Page 1954).
CUSUM_K = 0.5
#: Samples in a windowed chi-square.
WINDOW = 10
#: The period of the statistics kept for re-thresholding [s].
STAT_PERIOD_S = 60.0


@dataclass(frozen=True)
class Alarm:
    """One detector's threshold crossing."""

    t_s: float
    test: str  # the test's name in the budget, e.g. "star_tracker_1:cusum:1"
    stream: str  # what it watches, e.g. "innovation:star_tracker_1", "health:wing_2"
    kind: str  # "cusum", "window_chi2", "marginal" or "check"
    statistic: float
    threshold: float
    component: str  # suspected at once (before isolation): the stream's own component
    detail: str = ""

    def as_row(self) -> dict:
        return {
            "t_s": self.t_s,
            "test": self.test,
            "stream": self.stream,
            "kind": self.kind,
            "statistic": self.statistic,
            "threshold": self.threshold,
            "component": self.component,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class Stream:
    """A stream the bank watches: ``name`` (e.g. ``"innovation:sun_sensor_px"``), the component
    it belongs to, its kind (``"innovation"``, ``"parameter"``, ``"residual"``), its size
    (``dof``) and how often it is evaluated (``rate_per_h``, its largest: a stream that reports
    less often only spends less of its share)."""

    name: str
    component: str
    kind: str
    dof: int
    rate_per_h: float


def tests_of(stream: Stream) -> list[TestSpec]:
    """The tests of one stream (module docstring)."""
    if stream.kind == "parameter":
        return [TestSpec(f"{stream.name}:marginal", "marginal", stream.rate_per_h, dof=stream.dof)]
    specs = [
        TestSpec(f"{stream.name}:cusum:{i}", "cusum", stream.rate_per_h, k=CUSUM_K)
        for i in range(stream.dof)
    ]
    specs.append(
        TestSpec(
            f"{stream.name}:chi2", "window_chi2", stream.rate_per_h, window=WINDOW, dof=stream.dof
        )
    )
    return specs


class Monitor:
    """The detector bank (module docstring)."""

    def __init__(self, streams: Iterable[Stream], system_rate_per_h: float) -> None:
        self.streams = {s.name: s for s in streams}
        specs = [t for s in self.streams.values() for t in tests_of(s)]
        self.budget = FalseAlarmBudget(system_rate_per_h, specs)
        self._codes = {t.name: i for i, t in enumerate(specs)}
        self._test_names = [t.name for t in specs]
        self._stat_max = [0.0] * len(specs)
        self._stat_seen = [False] * len(specs)
        self._new: list[Alarm] = []
        det, code = self.budget.detector, self._codes
        self._marginal: dict[str, MarginalTest] = {
            n: det(f"{n}:marginal") for n, st in self.streams.items() if st.kind == "parameter"
        }
        #: stream -> (Stream, its CUSUMs, its chi-square, the CUSUMs' test codes, the
        #: chi-square's): what residual() reads per sample, looked up once
        self._plans: dict[str, tuple[Stream, list[Cusum], WindowChi2, list[int], int]] = {
            n: (
                st,
                [det(f"{n}:cusum:{i}") for i in range(st.dof)],
                det(f"{n}:chi2"),
                [code[f"{n}:cusum:{i}"] for i in range(st.dof)],
                code[f"{n}:chi2"],
            )
            for n, st in self.streams.items()
            if st.kind != "parameter"
        }
        self._stat_t: array = array("d")
        self._stat_code: array = array("h")
        self._stat_value: array = array("d")
        self._stat_next = -math.inf
        self.n_ignored = 0

    # --- feeding ------------------------------------------------------------------------

    def innovation(self, t_s: float, stream: str, nu: np.ndarray, S: np.ndarray, blank: bool):
        """A filter's innovation ``nu`` with covariance ``S`` on ``stream``."""
        plan = self._plans.get(stream)
        if plan is None:
            return
        w = whiten_small(nu.tolist(), S.tolist())
        if w is None or len(w) != len(plan[1]):
            self.n_ignored += 1
            return
        self.residual(t_s, stream, w, blank)

    def residual(
        self,
        t_s: float,
        stream: str,
        w: list[float],
        blank: bool,
        detail: str | Callable[[], str] = "",
    ) -> None:
        """Whitened components ``w`` (nominally N(0, 1) each) on ``stream``; ``detail`` for
        an alarm (what the caller knows of the cause, or a function that says it, called only
        when an alarm is raised), else the direction or "chi2"."""
        plan = self._plans.get(stream)
        if plan is None:
            return
        s, cus, chi, codes, chi_code = plan
        nis = 0.0
        for x in w:
            if not math.isfinite(x):
                self.n_ignored += 1
                return
            nis += x * x
        smax, seen = self._stat_max, self._stat_seen
        for i, c in enumerate(cus):
            v = c.update(w[i], blank)
            code = codes[i]
            if v > smax[code] or not seen[code]:
                smax[code], seen[code] = v, True
            if c.alarm:
                detail = detail() if callable(detail) else detail
                d = detail or ("up" if c.direction > 0 else "down")
                self._alarm(t_s, self._test_names[code], s, "cusum", v, c.h, d)
                c.reset()
        v = chi.update(nis, len(w), blank)
        if v > smax[chi_code] or not seen[chi_code]:
            smax[chi_code], seen[chi_code] = v, True
        if chi.alarm:
            detail = detail() if callable(detail) else detail
            thr = chi.threshold_for(chi.dof_total)
            self._alarm(t_s, self._test_names[chi_code], s, "window_chi2", v, thr, detail or "chi2")
            chi.reset()

    def parameter(
        self, t_s: float, stream: str, delta: np.ndarray, P: np.ndarray, blank: bool, detail=""
    ) -> float:
        """A fault parameter's estimate less nominal, ``delta``, with covariance ``P``;
        returns the statistic."""
        m = self._marginal.get(stream)
        if m is None:
            return 0.0
        m.update(delta, P, blank)
        self._keep(f"{stream}:marginal", m.statistic)
        if m.alarm and not blank:
            s = self.streams[stream]
            self._alarm(t_s, f"{stream}:marginal", s, "marginal", m.statistic, m.threshold, detail)
            m.alarm = False
        return m.statistic

    def check(self, t_s: float, stream: str, component: str, detail: str = "") -> None:
        """A rule no filter needs fired (a sensor silent, a tracker invalid out of the Sun)."""
        self._new.append(Alarm(t_s, stream, stream, "check", 1.0, 1.0, component, detail))

    # --- output -------------------------------------------------------------------------

    def take_new(self) -> list[Alarm]:
        """The alarms since the last call (the caller keeps what it wants of them)."""
        new, self._new = self._new, []
        return new

    def close_period(self, t_s: float) -> None:
        """Every :data:`STAT_PERIOD_S`: keep each test's largest statistic of the period."""
        if t_s < self._stat_next:
            return
        if self._stat_next > -math.inf:
            for i, seen in enumerate(self._stat_seen):
                if seen:
                    self._stat_t.append(t_s)
                    self._stat_code.append(i)
                    self._stat_value.append(self._stat_max[i])
        n = len(self._stat_max)
        self._stat_max = [0.0] * n
        self._stat_seen = [False] * n
        self._stat_next = t_s + STAT_PERIOD_S

    def statistics(self) -> dict[str, np.ndarray]:
        """Per period and test: the period's end ``t_s``, the test's name and the largest
        statistic reached (columnar; with :meth:`thresholds` a campaign can re-threshold)."""
        names = np.array(self._test_names or [""], dtype=str)
        code = (
            np.frombuffer(self._stat_code, dtype=np.int16)
            if self._stat_code
            else np.zeros(0, dtype=np.int16)
        )
        return {
            "t_s": np.array(self._stat_t, dtype=float),
            "test": names[code],
            "max_statistic": np.array(self._stat_value, dtype=float),
        }

    def thresholds(self) -> list[dict]:
        """The budget's table: each test's kind, rate, share of the rate and threshold."""
        return self.budget.table()

    # --- internals ----------------------------------------------------------------------

    def _keep(self, test: str, value: float) -> None:
        i = self._codes[test]
        if value > self._stat_max[i] or not self._stat_seen[i]:
            self._stat_max[i] = value
        self._stat_seen[i] = True

    def _alarm(self, t_s, test, s: Stream, kind, statistic, threshold, detail) -> None:
        self._new.append(
            Alarm(t_s, test, s.name, kind, float(statistic), float(threshold), s.component, detail)
        )


__all__ = ["CUSUM_K", "STAT_PERIOD_S", "WINDOW", "Alarm", "Monitor", "Stream", "tests_of"]

"""Filter consistency across Monte Carlo runs: NEES, ANEES and NIS against chi-square bands.

For a consistent filter the normalised estimation error squared ``NEES = e^T P^-1 e`` of an
n-dimensional error is chi-square(n); averaged over N independent runs at one time,
``N * ANEES`` is chi-square(N n), so the two-sided 95 % band of the ANEES is
``chi2.ppf([0.025, 0.975], N n) / N`` (Bar-Shalom, Li & Kirubarajan 2001, *Estimation with
Applications to Tracking and Navigation*, sec. 5.4.2, eq. 5.4.2-6 to -8). The same holds for the
NIS of m-dimensional innovations, averaged over the K innovations of a sensor.

:func:`probe_runs` runs seeded closed loops on estimated knowledge and samples, every
``every_s``, each filter's error against the truth (it is harness code: it may read the truth)
with its covariance; :func:`consistency_report` turns the samples into ANEES per time and its
band, and the NIS per sensor from the runs' innovation logs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from sim.models import quaternion as Q

__all__ = [
    "BLOCKS",
    "Band",
    "ConsistencySamples",
    "anees_band",
    "consistency_report",
    "nees",
    "probe_runs",
]


def nees(e: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``e^T P^-1 e`` of each row: ``e`` (..., n), ``P`` (..., n, n)."""
    e = np.asarray(e, dtype=float)
    return np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])


@dataclass(frozen=True)
class Band:
    """The two-sided chi-square band of an average of ``count`` chi-square(``dof``) values."""

    lo: float
    hi: float
    dof: int
    count: int
    probability: float

    def contains(self, value: float) -> bool:
        return self.lo <= value <= self.hi


def anees_band(count: int, dof: int, probability: float = 0.95) -> Band:
    """Band of the mean of ``count`` independent chi-square(``dof``) values (ANEES, mean NIS)."""
    if count < 1 or dof < 1:
        raise ValueError(f"count and dof must be >= 1, got {count}, {dof}")
    a = (1.0 - probability) / 2.0
    lo, hi = stats.chi2.ppf([a, 1.0 - a], count * dof) / count
    return Band(float(lo), float(hi), dof, count, probability)


@dataclass
class ConsistencySamples:
    """Errors and covariances of each filter, per run and sample time: ``errors[name]`` is
    (runs, times, n) and ``covs[name]`` (runs, times, n, n); ``innovations``: one innovation log
    (RunRecord.innovations) per run."""

    elapsed_s: np.ndarray
    errors: dict[str, np.ndarray] = field(default_factory=dict)
    covs: dict[str, np.ndarray] = field(default_factory=dict)
    innovations: list[dict] = field(default_factory=list)


#: The state blocks :func:`probe_runs` samples (name -> dimension): each filter whole, and
#: each part of it that a detector or the executive reads on its own.
BLOCKS = {
    "attitude+bias": 6,  # the attitude filter: [dtheta_b, gyro bias]
    "attitude": 3,
    "gyro_bias": 3,
    "orbit": 12,  # the orbit filter: spacecraft and small body, heliocentric
    "spacecraft": 6,
    "small_body": 6,
    "relative": 6,  # spacecraft from the small body: what the approach flies on
    "soc": 1,  # the packs' mean state of charge
}


def _errors(run) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each state block's error (truth minus estimate, in the filter's error coordinates) and
    its covariance, at the run's current time (a control step). The orbit blocks read the orbit
    filter's full covariance (the Knowledge carries the spacecraft's 6 x 6 only); it is the
    filter's at its own time, at most the camera's latency plus 10 s behind."""
    k = run.onboard.fsw.last_knowledge
    st = run.world.state
    b_true = run.sensors.components["gyro"].bias_rad_s
    # Attitude: q_true = q_hat (x) exp(dtheta_b) (the MEKF's error definition), bias error.
    e_att = np.concatenate([Q.error_rotvec(k.q_i_b, st.q_i_b), b_true - k.gyro_bias_rad_s])
    e_sc = np.concatenate([st.r_sc_sun_i - k.r_sc_sun_i, st.v_sc_sun_i - k.v_sc_sun_i])
    e_sb = np.concatenate([st.r_sb_sun_i - k.r_sb_sun_i, st.v_sb_sun_i - k.v_sb_sun_i])
    P = np.asarray(run.onboard.fsw.knowledge.orbit.estimate.P)
    P_sc, P_sb, P_x = P[:6, :6], P[6:12, 6:12], P[:6, 6:12]
    P_att = k.P_attitude
    e_soc = np.array([float(np.mean(st.battery_soc)) - k.soc])
    return {
        "attitude+bias": (e_att, P_att),
        "attitude": (e_att[:3], P_att[:3, :3]),
        "gyro_bias": (e_att[3:], P_att[3:, 3:]),
        "orbit": (np.concatenate([e_sc, e_sb]), P[:12, :12]),
        "spacecraft": (e_sc, P_sc),
        "small_body": (e_sb, P_sb),
        "relative": (e_sc - e_sb, P_sc + P_sb - P_x - P_x.T),
        "soc": (e_soc, np.array([[k.soc_sigma**2]])),
    }


def probe_runs(
    scenario,
    seeds: Sequence[int],
    duration_s: float,
    every_s: float = 60.0,
    skip_s: float = 0.0,
) -> ConsistencySamples:
    """Run the closed loop on estimated knowledge once per seed, sampling every ``every_s``
    (a whole number of control steps) after ``skip_s``."""
    from awareness.harness.runner import ESTIMATED, build

    times = np.arange(skip_s + every_s, duration_s + 0.5 * every_s, every_s)
    per: dict[str, list[list]] = {}
    cov: dict[str, list[list]] = {}
    logs = []
    for seed in seeds:
        run = build(scenario, seed=seed, knowledge=ESTIMATED, duration_s=duration_s)
        run.start(duration_s)
        dt = run.world.clock.dt_s
        rows: dict[str, list] = {}
        crow: dict[str, list] = {}
        for t in times:
            run.advance_to(round(t / dt))
            for name, (e, P) in _errors(run).items():
                rows.setdefault(name, []).append(e)
                crow.setdefault(name, []).append(P)
        for name in rows:
            per.setdefault(name, []).append(rows[name])
            cov.setdefault(name, []).append(crow[name])
        logs.append(run.onboard.innovation_log())
    return ConsistencySamples(
        elapsed_s=times,
        errors={n: np.array(v) for n, v in per.items()},
        covs={n: np.array(v) for n, v in cov.items()},
        innovations=logs,
    )


def sensor_kind(sensor_id: str) -> str:
    """Sensors of one kind pooled for the NIS (star_tracker_1 and _2, the six sun sensors)."""
    for prefix in ("star_tracker", "sun_sensor", "battery_voltage", "battery_current"):
        if sensor_id.startswith(prefix):
            return prefix
    return sensor_id


def consistency_report(samples: ConsistencySamples, probability: float = 0.95) -> dict:
    """ANEES per filter and time with its band, the fraction of times inside it, the
    time-averaged ANEES (with the band of all samples pooled), and the mean NIS per sensor kind
    (accepted updates, all runs) with its band."""
    out: dict = {"filters": {}, "nis": {}}
    for name, e in samples.errors.items():
        v = nees(e, samples.covs[name])  # (runs, times)
        n_runs, _, dim = e.shape
        band = anees_band(n_runs, dim, probability)
        anees_t = v.mean(axis=0)
        pooled = anees_band(v.size, dim, probability)
        out["filters"][name] = {
            "dim": dim,
            "runs": n_runs,
            "anees_t": anees_t,
            "band": band,
            "inside_fraction": float(np.mean((anees_t >= band.lo) & (anees_t <= band.hi))),
            "anees": float(v.mean()),
            "pooled_band": pooled,
        }
    pools: dict[str, list] = {}
    for log in samples.innovations:
        if log is None:
            continue
        ok = log["accepted"] & (log["dof"] > 0)
        for sid, nis, dof in zip(log["sensor_id"][ok], log["nis"][ok], log["dof"][ok], strict=True):
            pools.setdefault(sensor_kind(str(sid)), []).append((nis, int(dof)))
    for kind, rows in sorted(pools.items()):
        nis = np.array([r[0] for r in rows])
        dof = rows[0][1]
        out["nis"][kind] = {
            "count": nis.size,
            "dof": dof,
            "mean": float(nis.mean()),
            "band": anees_band(nis.size, dof, probability),
        }
    return out

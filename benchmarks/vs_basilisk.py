"""Benchmark: this project's day beside a comparable Basilisk closed loop, in one process run.

Runs, in this one process: the Basilisk closed loop below (when ``bsk`` is importable), and
four days of this project's default scenario (:data:`CASES`): the truth alone; the closed loop
(sensors and flight software) on perfect knowledge; on the onboard estimators alone
(``[awareness] enabled = false``); and the default run, on the estimators with the awareness
(fusion graph, detectors, isolation, response). Prints the wall time of each per simulated day,
the ratios to Basilisk, and the targets with pass/fail (truth only within 2x of Basilisk's
closed loop; closed loop within 4x; the default run with awareness within 2x, issue "Fast with
everything on"); the last line printed is one JSON object. The per-second profile of the
default run is benchmarks/closed_loop_profile.py.

The Basilisk scenario (bsk 2.12, built by :func:`build_basilisk`): a 178 kg hub, four
Honeywell HR12 wheels in a pyramid, Sun and small-body (Bennu, mu 4.89 m^3/s^2) point-mass
gravity with the small body on a Keplerian ephemeris (planetEphemeris) and the spacecraft on a
1 km circular orbit about it, simpleSolarPanel + simplePowerSink + simpleBattery, and
simpleNav -> inertial3D -> attTrackingError -> mrpFeedback -> rwMotorTorque; dynamics (RK4)
and flight software at a 1 s step. simpleNav's NOISE IS ON: with it off, Basilisk's states
settle to subnormal floats and the loop runs about 2.4x slower, which would flatter us.

Ours is timed as whole ``simulate()`` calls (building included); Basilisk as build +
InitializeSimulation + ExecuteSimulation (the build is a few ms). Note that our default scenario
steps attitude at 0.1 s (10x Basilisk's steps) with its own truth fidelity (see
sim/scenarios/default.toml); the comparison is of a day of each as configured.

Numba compilation (cached on disk) is kept out of the timed runs by a short warm-up run of each
case first. The first-run cost is reported on its own, twice, each in a fresh subprocess with
NUMBA_CACHE_DIR set to an empty temporary directory that imports the project and runs the same
warm-ups twice (the first compiles, the second shows what is left once compiled): serially, the
kernels compiled one after another as the runs reach them; and in parallel, with
``awareness.harness.warmup.warm_up()`` first (the kernels compiled in a few processes at once, as
a user's first ``awareness run`` now does), its seconds added to the first-run cost and its CPU
seconds (this process's and its workers') reported beside. The target "first-run compile under
10 s" is judged on the parallel figure; both are printed. ``--no-cold`` skips both.

    pip install -e '.[peer]'          # Basilisk (bsk 2.12.x); optional, ours runs without it
    python benchmarks/vs_basilisk.py [--duration 1d | --hours 24] [--repeat 1] [--strict]
                                     [--cold-repeat 1] [--json-out results.jsonl]

Without ``bsk`` it prints how to install it and still runs and prints ours (exit 0).
``--strict`` exits 1 when a target is missed (or Basilisk is absent).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DAY_S = 86400.0
TRUTH_TARGET_X = 2.0  # truth only within 2x of Basilisk's closed loop
CLOSED_TARGET_X = 4.0  # closed loop within 4x
AWARE_TARGET_X = 2.0  # the default run (estimates, awareness on) within 2x (issue "Fast with...")
COMPILE_TARGET_S = 10.0  # first-run compile under 10 s (judged with the parallel warm-up)
INSTALL_HINT = (
    "Basilisk (bsk) is not importable, so there is no peer figure. Install the optional extra:\n"
    "    pip install -e '.[peer]'        (or: pip install 'bsk>=2.12,<2.13')\n"
    "(a 73 MB wheel, 270 MB installed, about 15 s; it pins numpy<=2.4.6 and matplotlib<=3.10.9)"
)
CASES = {
    "truth": {"knowledge": None, "with_sensors": False},  # truth only
    "closed": {"knowledge": "perfect"},  # truth, sensors, flight software on perfect knowledge
    # ... on the onboard estimators alone ([awareness] enabled = false)
    "estimated": {"knowledge": "estimated", "awareness": False},
    # ... and with the awareness (graph, detectors, isolation, response): the default run
    "aware": {"knowledge": "estimated"},
}


# --- Basilisk -------------------------------------------------------------------------------
# Built after the peer reference we were given, /work/shared/peer/basilisk_closed_loop.py
# (its "--level full --smallbody --navnoise" case; see the README beside it), which it follows
# closely: same hub, wheels, gravity, ephemeris, power, nav noise and gains.


def basilisk_version() -> str | None:
    """bsk's version, or None when it is not importable."""
    try:
        import Basilisk
        from Basilisk.simulation import spacecraft  # noqa: F401  (the compiled part loads)
    except ImportError:
        return None
    return str(Basilisk.__version__)


def build_basilisk(dt_s: float = 1.0):
    """The Basilisk closed loop: returns (sim, handles), where ``handles`` keeps every SWIG
    object alive for the run (Basilisk does not hold Python references to its modules)."""
    from Basilisk.architecture import messaging
    from Basilisk.fswAlgorithms import attTrackingError, inertial3D, mrpFeedback, rwMotorTorque
    from Basilisk.simulation import (
        planetEphemeris,
        reactionWheelStateEffector,
        simpleBattery,
        simpleNav,
        simplePowerSink,
        simpleSolarPanel,
        spacecraft,
    )
    from Basilisk.utilities import (
        SimulationBaseClass,
        fswSetupRW,
        macros,
        orbitalMotion,
        simIncludeGravBody,
        simIncludeRW,
    )

    h: dict = {}
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("proc")
    proc.addTask(sim.CreateNewTask("dyn", macros.sec2nano(dt_s)))
    proc.addTask(sim.CreateNewTask("fsw", macros.sec2nano(dt_s)))

    # Hub: 178 kg cuboid 1.0 x 1.2 x 1.5 m.
    m, a, b, c = 178.0, 1.0, 1.2, 1.5
    inertia = np.diag(
        [m / 12 * (b * b + c * c), m / 12 * (a * a + c * c), m / 12 * (a * a + b * b)]
    )
    sc = spacecraft.Spacecraft()
    sc.ModelTag = "sc"
    sc.hub.mHub = m
    sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
    sc.hub.IHubPntBc_B = inertia.tolist()
    sim.AddModelToTask("dyn", sc, 10)
    h["sc"] = sc

    # Gravity: the Sun (central, at the origin) and the small body on a Kepler ephemeris.
    gf = simIncludeGravBody.gravBodyFactory()
    sun = gf.createSun()
    sun.isCentralBody = True
    mu_sun = orbitalMotion.MU_SUN * 1e9  # m^3/s^2
    oe = orbitalMotion.ClassicElements()
    oe.a = 1.1259 * orbitalMotion.AU * 1000
    oe.e = 0.2037
    oe.i = 6.03 * macros.D2R
    oe.Omega = 2.06 * macros.D2R
    oe.omega = 66.22 * macros.D2R
    oe.f = 0.0
    r_body, v_body = (np.array(x, dtype=float) for x in orbitalMotion.elem2rv(mu_sun, oe))
    eph = planetEphemeris.PlanetEphemeris()
    eph.ModelTag = "eph"
    eph.setPlanetNames(planetEphemeris.StringVector(["bennu"]))
    poe = planetEphemeris.ClassicElements()
    for k in ("a", "e", "i", "Omega", "omega", "f"):
        setattr(poe, k, getattr(oe, k))
    eph.planetElements = planetEphemeris.classicElementVector([poe])
    eph.rightAscension = planetEphemeris.DoubleVector([86.6 * macros.D2R])
    eph.declination = planetEphemeris.DoubleVector([-65.1 * macros.D2R])
    eph.lst0 = planetEphemeris.DoubleVector([0.0])
    eph.rotRate = planetEphemeris.DoubleVector([2 * np.pi / (4.296 * 3600.0)])
    sim.AddModelToTask("dyn", eph, 100)
    bennu = gf.createCustomGravObject("bennu", 4.89)  # m^3/s^2
    bennu.planetBodyInMsg.subscribeTo(eph.planetOutMsgs[0])
    gf.addBodiesTo(sc)
    h.update(gf=gf, eph=eph)
    mu_b, r_orb = 4.89, 1000.0  # 1 km circular orbit about the small body
    r0 = r_body + np.array([r_orb, 0.0, 0.0])
    v0 = v_body + np.array([0.0, np.sqrt(mu_b / r_orb), 0.0])
    sc.hub.r_CN_NInit = r0.reshape(3, 1).tolist()
    sc.hub.v_CN_NInit = v0.reshape(3, 1).tolist()
    sc.hub.sigma_BNInit = [[0.1], [0.2], [-0.3]]
    sc.hub.omega_BN_BInit = [[0.001], [-0.01], [0.03]]

    # Four reaction wheels in a pyramid (54.74 deg elevation, 45 deg + k 90 deg azimuth).
    rwf = simIncludeRW.rwFactory()
    beta = np.deg2rad(54.74)
    for i, th in enumerate(np.deg2rad([45.0, 135.0, 225.0, 315.0])):
        g = [np.cos(beta) * np.cos(th), np.cos(beta) * np.sin(th), np.sin(beta)]
        rwf.create(
            "Honeywell_HR12",
            g,
            maxMomentum=12.0,
            Omega=100.0 + 50 * i,
            RWModel=messaging.BalancedWheels,
        )
    rw_eff = reactionWheelStateEffector.ReactionWheelStateEffector()
    rw_eff.ModelTag = "RW"
    rwf.addToSpacecraft(sc.ModelTag, rw_eff, sc)
    sim.AddModelToTask("dyn", rw_eff, 9)
    h.update(rwf=rwf, rw_eff=rw_eff)

    # Navigation sensor with its noise ON (18 states: r v sigma omega sun-vector dv).
    nav = simpleNav.SimpleNav()
    nav.ModelTag = "nav"
    sd = [10.0] * 3 + [0.01] * 3 + [1e-4] * 3 + [1e-6] * 3 + [1e-3] * 3 + [1e-4] * 3
    nav.PMatrix = np.diag(sd).tolist()
    nav.walkBounds = [10 * x for x in sd]
    sim.AddModelToTask("dyn", nav, 5)
    h["nav"] = nav

    # Flight software: inertial pointing, MRP feedback (no integral term), wheel torque mapping.
    ref = inertial3D.inertial3D()
    ref.ModelTag = "ref"
    ref.sigma_R0N = [0.0, 0.0, 0.0]
    err = attTrackingError.attTrackingError()
    err.ModelTag = "err"
    ctl = mrpFeedback.mrpFeedback()
    ctl.ModelTag = "ctl"
    ctl.K, ctl.P, ctl.Ki, ctl.integralLimit = 2.0, 10.0, -1.0, 0.0
    rwm = rwMotorTorque.rwMotorTorque()
    rwm.ModelTag = "rwm"
    rwm.controlAxes_B = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    for mod, prio in ((ref, 10), (err, 9), (ctl, 8), (rwm, 7)):
        sim.AddModelToTask("fsw", mod, prio)
    vc = messaging.VehicleConfigMsgPayload()
    vc.ISCPntB_B = inertia.flatten().tolist()
    vc_msg = messaging.VehicleConfigMsg().write(vc)
    fswSetupRW.clearSetup()
    for rw in rwf.rwList.values():
        fswSetupRW.create(np.array(rw.gsHat_B).flatten(), rw.Js, 0.2)
    rw_par_msg = fswSetupRW.writeConfigMessage()
    nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    err.attNavInMsg.subscribeTo(nav.attOutMsg)
    err.attRefInMsg.subscribeTo(ref.attRefOutMsg)
    ctl.guidInMsg.subscribeTo(err.attGuidOutMsg)
    ctl.vehConfigInMsg.subscribeTo(vc_msg)
    ctl.rwParamsInMsg.subscribeTo(rw_par_msg)
    ctl.rwSpeedsInMsg.subscribeTo(rw_eff.rwSpeedOutMsg)
    rwm.rwParamsInMsg.subscribeTo(rw_par_msg)
    rwm.vehControlInMsg.subscribeTo(ctl.cmdTorqueOutMsg)
    rw_eff.rwMotorCmdInMsg.subscribeTo(rwm.rwMotorTorqueOutMsg)
    h.update(ref=ref, err=err, ctl=ctl, rwm=rwm, vc_msg=vc_msg, rw_par_msg=rw_par_msg)

    # Power: a 2 m^2, 25 % panel facing the Sun at sigma_BN = 0, an 80 W load, a 1 kWh battery.
    sun_p = messaging.SpicePlanetStateMsgPayload()
    sun_p.PositionVector = [0.0, 0.0, 0.0]
    sun_p.PlanetName = "sun"
    sun_msg = messaging.SpicePlanetStateMsg().write(sun_p)
    panel = simpleSolarPanel.SimpleSolarPanel()
    panel.ModelTag = "panel"
    panel.setPanelParameters((-r0 / np.linalg.norm(r0)).tolist(), 2.0, 0.25)
    panel.stateInMsg.subscribeTo(sc.scStateOutMsg)
    panel.sunInMsg.subscribeTo(sun_msg)
    sink = simplePowerSink.SimplePowerSink()
    sink.ModelTag = "load"
    sink.nodePowerOut = -80.0
    bat = simpleBattery.SimpleBattery()
    bat.ModelTag = "bat"
    bat.storageCapacity = 3.6e6  # W s
    bat.storedCharge_Init = 1.8e6
    bat.addPowerNodeToModel(panel.nodePowerOutMsg)
    bat.addPowerNodeToModel(sink.nodePowerOutMsg)
    for mod, prio in ((panel, 4), (sink, 3), (bat, 2)):
        sim.AddModelToTask("dyn", mod, prio)
    h.update(sun_msg=sun_msg, panel=panel, sink=sink, bat=bat)
    return sim, h


def run_basilisk(duration_s: float) -> dict:
    """Build, initialise and run the Basilisk loop for ``duration_s``; wall times and checks."""
    from Basilisk.utilities import macros

    gc.collect()
    t0 = time.perf_counter()
    sim, h = build_basilisk()
    sim.InitializeSimulation()
    t1 = time.perf_counter()
    sim.ConfigureStopTime(macros.sec2nano(duration_s))
    sim.ExecuteSimulation()
    t2 = time.perf_counter()
    st = h["sc"].scStateOutMsg.read()
    nav = h["nav"].attOutMsg.read()
    r_body = np.array(h["eph"].planetOutMsgs[0].read().PositionVector)
    return {
        "wall_s": t2 - t0,
        "build_init_s": t1 - t0,
        "run_s": t2 - t1,
        "simulated_s": sim.TotalSim.CurrentNanos * 1e-9,
        # Noise on: the navigated attitude differs from the truth by about its 1e-4 sigma.
        "nav_minus_truth_sigma": float(np.max(np.abs(np.subtract(nav.sigma_BN, st.sigma_BN)))),
        "sigma_BN_end": [float(x) for x in st.sigma_BN],
        "dist_to_small_body_m": float(np.linalg.norm(np.array(st.r_BN_N) - r_body)),
        "battery_end_Ws": float(h["bat"].batPowerOutMsg.read().storageLevel),
    }


# --- this project ---------------------------------------------------------------------------


def run_ours(case: str, duration_s: float) -> dict:
    """One whole simulate() call of the default scenario (``case`` a key of :data:`CASES`)."""
    from awareness.harness.runner import simulate
    from sim.scenario import default_scenario, with_overrides

    s = default_scenario()
    kw = dict(CASES[case])
    if not kw.pop("awareness", True):
        s = with_overrides(s, awareness={"enabled": False})
    gc.collect()
    t0 = time.perf_counter()
    r = simulate(s, duration_s=duration_s, **kw)
    wall = time.perf_counter() - t0
    if not r.complete:
        raise RuntimeError(f"our {case} run stopped early: {r.reason}")
    return {"wall_s": wall, "attitude_step_s": s.steps.attitude_s}


def cold_probe(warmup_s: float, parallel: bool = False) -> dict:
    """(In the fresh subprocess.) Import the project, with ``parallel`` warm the numba cache up
    (awareness.harness.warmup.warm_up), and run each warm-up twice."""
    import resource

    t0 = time.perf_counter()
    import awareness.harness.runner  # noqa: F401
    import sim.scenario  # noqa: F401

    out: dict = {"import_s": time.perf_counter() - t0}
    if parallel:
        from awareness.harness.warmup import warm_up

        r0 = resource.getrusage(resource.RUSAGE_SELF)
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t1 = time.perf_counter()
        report = warm_up()
        out["warm_up_s"] = time.perf_counter() - t1
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        out["warm_up_cpu_s"] = sum(
            b - a
            for a, b in (
                (r0.ru_utime, r1.ru_utime),
                (r0.ru_stime, r1.ru_stime),
                (c0.ru_utime, c1.ru_utime),
                (c0.ru_stime, c1.ru_stime),
            )
        )
        out["warm_up"] = report
    for rnd in ("first", "again"):
        for case in CASES:
            out[f"{case}_{rnd}_s"] = run_ours(case, warmup_s)["wall_s"]
    return out


def measure_cold(warmup_s: float, parallel: bool = False) -> dict:
    """First-run (compile) cost: this script's --cold-probe in a fresh interpreter whose numba
    cache is an empty temporary directory; with ``parallel``, warm_up() first (its seconds are
    part of the first-run cost)."""
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--cold-probe"]
        cmd += ["--warmup", repr(warmup_s)] + (["--parallel-probe"] if parallel else [])
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        total = time.perf_counter() - t0
        n_cached = sum(1 for f in Path(cache).rglob("*.nbi"))
    if p.returncode != 0:
        return {"error": (p.stderr.strip().splitlines() or ["?"])[-1]}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    first = sum(out[f"{c}_first_s"] for c in CASES)
    again = sum(out[f"{c}_again_s"] for c in CASES)
    warm = out.get("warm_up_s", 0.0)
    out.update(
        parallel=parallel,
        process_wall_s=total,
        warmups_first_s=first,
        # what the first pass (and the warm-up before it) cost beyond a compiled pass
        compile_s=warm + first - again,
        numba_index_files=n_cached,  # > 0: the empty cache directory was really used
    )
    return out


def _median_probe(probes: list[dict]) -> dict:
    """The probe of median compile time (the first error if every one failed), with the
    compile times of all of them."""
    ok = sorted((p for p in probes if "error" not in p), key=lambda p: p["compile_s"])
    if not ok:
        return probes[0]
    return {**ok[(len(ok) - 1) // 2], "compile_s_all": [p["compile_s"] for p in probes if p in ok]}


def subnormals_kept() -> bool:
    """True unless something in this process set flush-to-zero / denormals-are-zero."""
    x = np.array([2.2250738585072014e-308])  # smallest normal double
    return bool((x / 4.0)[0] != 0.0)


# --- main -----------------------------------------------------------------------------------


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--duration", default="1d", help="simulated time, e.g. 1d, 6h, 3600 (default 1d)"
    )
    p.add_argument("--hours", type=float, help="shorthand: simulated hours (overrides --duration)")
    p.add_argument("--warmup", default="120s", help="simulated time of each warm-up run (120s)")
    p.add_argument("--repeat", type=int, default=1, help="timed runs of each of ours (median)")
    p.add_argument("--bsk-repeat", type=int, default=3, help="timed Basilisk runs (median)")
    p.add_argument("--no-cold", action="store_true", help="skip the cold-cache first-run probes")
    p.add_argument(
        "--cold-repeat",
        type=int,
        default=1,
        help="cold-cache probes of each kind, alternated (the median is reported; default 1)",
    )
    p.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    p.add_argument("--json-out", help="also append the JSON line to this file")
    p.add_argument("--cold-probe", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--parallel-probe", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    from sim.scenario import parse_duration_s

    warmup_s = parse_duration_s(args.warmup, "--warmup")
    if args.cold_probe:
        print(json.dumps(cold_probe(warmup_s, parallel=args.parallel_probe)), flush=True)
        return 0
    duration = 3600.0 * args.hours if args.hours is not None else parse_duration_s(args.duration)
    if not duration > 0.0:
        p.error("the duration must be > 0")
    per_day = DAY_S / duration
    load0 = _load()

    bsk = basilisk_version()
    if bsk is None:
        print(INSTALL_HINT, flush=True)

    cold = cold_par = None
    if not args.no_cold:
        probes: dict[bool, list[dict]] = {False: [], True: []}
        for i in range(max(args.cold_repeat, 1)):  # alternated, so that a change of load shows
            for parallel in (False, True):
                kind = "with the parallel warm-up" if parallel else "serial"
                print(
                    f"first run from a cold numba cache (fresh subprocess), {kind} "
                    f"({i + 1}/{max(args.cold_repeat, 1)}) ...",
                    flush=True,
                )
                probes[parallel].append(measure_cold(warmup_s, parallel=parallel))
        cold, cold_par = _median_probe(probes[False]), _median_probe(probes[True])
    compile_s = cold_par.get("compile_s") if cold_par else None
    compile_ok = compile_s is not None and compile_s < COMPILE_TARGET_S

    # Warm-ups (numba from its on-disk cache; Basilisk's first-touch costs), not timed as runs.
    warm: dict = {}
    for case in CASES:
        warm[case] = run_ours(case, warmup_s)["wall_s"]
    if bsk is not None:
        warm["basilisk"] = run_basilisk(warmup_s)["wall_s"]

    # Timed runs, Basilisk's interleaved with ours so that a change of machine load shows in
    # both: B, truth, B, closed, B (and the rest of either at the end).
    runs: dict[str, list[dict]] = {"basilisk": [], **{c: [] for c in CASES}}
    order: list[str] = []
    for _ in range(max(args.repeat, 1)):
        order += list(CASES)
    n_b = max(args.bsk_repeat, 1) if bsk is not None else 0
    seq: list[str] = []
    for i in range(max(len(order), n_b)):
        if i < n_b:
            seq.append("basilisk")
        if i < len(order):
            seq.append(order[i])
    for what in seq:
        print(f"  running {what} for {duration / 3600:g} h simulated ...", flush=True)
        runs[what].append(
            run_basilisk(duration) if what == "basilisk" else run_ours(what, duration)
        )

    def med(what: str) -> float | None:
        walls = [r["wall_s"] for r in runs[what]]
        return statistics.median(walls) * per_day if walls else None

    b_day, t_day, c_day = med("basilisk"), med("truth"), med("closed")
    e_day, a_day = med("estimated"), med("aware")
    e_x = e_day / b_day if b_day else None
    a_x = a_day / b_day if b_day else None
    a_ok = a_x is not None and a_x <= AWARE_TARGET_X
    t_x = t_day / b_day if b_day else None
    c_x = c_day / b_day if b_day else None
    t_ok = t_x is not None and t_x <= TRUTH_TARGET_X
    c_ok = c_x is not None and c_x <= CLOSED_TARGET_X
    att_s = runs["truth"][0]["attitude_step_s"]
    load1 = _load()

    def verdict(x: float | None, target: float, ok: bool) -> str:
        if x is None:
            return f"target <= {target:g}x: n/a (no Basilisk)"
        return f"{x:5.2f}x Basilisk   target <= {target:g}x: {'PASS' if ok else 'FAIL'}"

    print()
    print(
        f"Basilisk {bsk or '(absent)'} vs this project: default scenario, "
        f"{duration / 3600:g} h simulated; wall seconds per simulated day"
    )
    print(
        f"  machine: {os.cpu_count()} CPUs, load average {load0:.2f} at start, {load1:.2f} at end"
    )
    if b_day is not None:
        b0 = runs["basilisk"][-1]
        walls = " ".join(f"{r['wall_s'] * per_day:.2f}" for r in runs["basilisk"])
        print(
            f"  Basilisk closed loop (1 s step, nav noise on)  {b_day:8.2f} s   "
            f"median of {len(runs['basilisk'])}: {walls}"
        )
        print(
            f"      checks: simulated {b0['simulated_s']:.0f} s, nav-truth |dsigma| "
            f"{b0['nav_minus_truth_sigma']:.1e} (noise on), {b0['dist_to_small_body_m']:.1f} m "
            f"from the small body, subnormal floats kept: {subnormals_kept()}"
        )
    print(
        f"  ours truth only (attitude {att_s:g} s)          {t_day:8.2f} s   "
        f"{verdict(t_x, TRUTH_TARGET_X, t_ok)}"
    )
    print(
        f"  ours closed loop (perfect knowledge)      {c_day:8.2f} s   "
        f"{verdict(c_x, CLOSED_TARGET_X, c_ok)}"
    )
    print(
        f"  ours closed loop (estimators alone)       {e_day:8.2f} s   "
        + (f"{e_x:5.2f}x Basilisk, " if e_x else "")
        + f"{e_day / c_day:.2f}x the closed loop on perfect knowledge (no target)"
    )
    print(
        f"  ours default run (estimators + awareness) {a_day:8.2f} s   "
        f"{verdict(a_x, AWARE_TARGET_X, a_ok)}; awareness +{100 * (a_day / e_day - 1):.0f} %"
    )
    print(
        f"  warm-up runs of {warmup_s:g} s, numba from its on-disk cache: truth "
        f"{warm['truth']:.2f} s, closed loop {warm['closed']:.2f} s"
        + (f", Basilisk {warm['basilisk']:.3f} s" if "basilisk" in warm else "")
    )
    if cold is not None and "error" in cold:
        print(f"  first run from a cold numba cache: probe failed: {cold['error']}")
    elif cold is not None:
        print(
            f"  first run from a cold numba cache, serial (fresh process): "
            f"{cold['process_wall_s']:.1f} s in all; import {cold['import_s']:.2f} s, warm-ups "
            f"{cold['warmups_first_s']:.2f} s of which compile ~{cold['compile_s']:.2f} s "
            f"(truth {cold['truth_first_s']:.2f} -> {cold['truth_again_s']:.2f} s, closed loop "
            f"{cold['closed_first_s']:.2f} -> {cold['closed_again_s']:.2f} s, estimators "
            f"{cold['estimated_first_s']:.2f} -> {cold['estimated_again_s']:.2f} s, with "
            f"awareness {cold['aware_first_s']:.2f} -> {cold['aware_again_s']:.2f} s once compiled)"
        )
    if cold_par is not None and "error" in cold_par:
        print(f"  first run with the parallel warm-up: probe failed: {cold_par['error']}")
    elif cold_par is not None:
        w = cold_par["warm_up"]
        print(
            f"  first run from a cold numba cache, parallel warm-up first (fresh process): "
            f"{cold_par['process_wall_s']:.1f} s in all; warm_up() {cold_par['warm_up_s']:.2f} s "
            f"({w['compiled']} kernel signatures in {w['jobs']} processes, "
            f"{cold_par['warm_up_cpu_s']:.1f} CPU s), then warm-ups "
            f"{cold_par['warmups_first_s']:.2f} s: compile ~{cold_par['compile_s']:.2f} s"
        )
    if cold_par is not None and len(cold_par.get("compile_s_all", ())) > 1:
        print(
            "  (median of the probes: serial "
            + ", ".join(f"{x:.1f}" for x in cold.get("compile_s_all", ()))
            + " s; parallel "
            + ", ".join(f"{x:.1f}" for x in cold_par["compile_s_all"])
            + " s)"
        )
    if cold_par is not None and compile_s is not None:
        serial = f"{cold['compile_s']:.2f} s" if cold and "compile_s" in cold else "n/a"
        print(
            f"  first-run compile (parallel warm-up, as 'awareness run' does) {compile_s:6.2f} s"
            f"   target < {COMPILE_TARGET_S:g} s: {'PASS' if compile_ok else 'FAIL'} "
            f"(serial, without it: {serial})"
        )
    if bsk is None:
        print("  (no Basilisk figure: pip install -e '.[peer]' to compare)")

    result = {
        "benchmark": "vs_basilisk",
        "bsk": bsk,
        "simulated_s": duration,
        "cpus": os.cpu_count(),
        "load_avg": [load0, load1],
        "per_day_wall_s": {
            "basilisk_closed_loop": b_day,
            "truth_only": t_day,
            "closed_loop": c_day,
            "closed_loop_estimated": e_day,
            "default_run_awareness": a_day,
        },
        "ratio_to_basilisk": {
            "truth_only": t_x,
            "closed_loop": c_x,
            "estimated": e_x,
            "awareness": a_x,
        },
        "targets": {
            "truth_only_max_x": TRUTH_TARGET_X,
            "truth_only_pass": t_ok if bsk else None,
            "closed_loop_max_x": CLOSED_TARGET_X,
            "closed_loop_pass": c_ok if bsk else None,
            "awareness_max_x": AWARE_TARGET_X,
            "awareness_pass": a_ok if bsk else None,
            "first_run_compile_max_s": COMPILE_TARGET_S,
            "first_run_compile_pass": compile_ok if compile_s is not None else None,
            "first_run_compile_judged_on": "parallel warm-up",
        },
        "runs_wall_s": {k: [r["wall_s"] for r in v] for k, v in runs.items()},
        "basilisk_checks": (
            {k: v for k, v in runs["basilisk"][-1].items() if k != "wall_s"}
            if runs["basilisk"]
            else None
        ),
        "warmup_s": warmup_s,
        "warmup_wall_s": warm,
        "cold_first_run": cold,  # serial
        "cold_first_run_parallel": cold_par,  # awareness.harness.warmup.warm_up() first
        "subnormals_kept": subnormals_kept(),
    }
    line = json.dumps(result)
    print(line, flush=True)
    if args.json_out:
        with open(args.json_out, "a", encoding="utf-8") as f:
            f.write(line + "\n")
    if args.strict and not (t_ok and c_ok and a_ok and (compile_ok or compile_s is None)):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

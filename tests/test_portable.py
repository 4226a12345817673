"""The truth, the sensors and the flight software compute the same bits on every CPU
(sim.models.portable states the rule): their arithmetic is a stated order of IEEE operations and
libm, never BLAS/LAPACK (whose kernels OpenBLAS picks by the CPU) nor numpy's CPU-dispatched
functions (AVX2 and AVX-512 variants of sin, cos, exp, arctan2, power, ...).

Three checks, each able to fail:
- the functions of sim.models.portable against numpy and libm;
- runs in child processes with OpenBLAS's kernels and numpy's dispatch forced down
  (``OPENBLAS_CORETYPE``, ``NPY_DISABLE_CPU_FEATURES``) give records equal bit for bit to the same
  runs here: what a machine with other kernels (AVX-512's, say) would change, these change too,
  wherever the code still reaches BLAS or a dispatched numpy function on this machine;
- the code a run executes holds no call that reaches them (``@``, ``dot``, ``np.linalg`` solves
  and vector norms, ``einsum``, numpy's dispatched transcendental functions, scipy.stats), found
  from the lines a run executes and the syntax tree of each: this catches the AVX-512-only paths
  that this machine cannot take. The onboard estimators (awareness.onboard.estimation but its
  link model) are the stated exception (README, "Reproducibility").
"""

from __future__ import annotations

import ast
import functools
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from awareness.harness.platform import forced_variants, platform_info, run_in_child
from awareness.harness.runner import simulate
from sim.models import portable
from sim.scenario import default_scenario, undispersed

ROOT = Path(__file__).resolve().parent.parent
finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


# --- the functions ------------------------------------------------------------------------------


@given(arrays(float, 5, elements=finite), arrays(float, 5, elements=finite))
def test_dot_and_norm_are_the_index_ordered_sums(a, b):
    s = 0.0
    for x, y in zip(a.tolist(), b.tolist(), strict=True):
        s += x * y
    assert portable.dot(a, b) == s
    assert portable.norm(a) == math.sqrt(portable.dot(a, a))
    assert portable.norm(a) == pytest.approx(np.linalg.norm(a), rel=1e-14, abs=1e-300)


@given(arrays(float, (4, 3), elements=finite), arrays(float, (3, 5), elements=finite))
def test_matmul_matvec_and_rowdot_agree_with_numpy(A, B):
    scale = 1.0 + np.abs(A) @ np.abs(B)  # the rounding bound of each entry
    assert np.all(np.abs(portable.matmul(A, B) - A @ B) <= 1e-14 * scale)
    v = B[:, 0]
    assert np.all(np.abs(portable.matvec(A, v) - A @ v) <= 1e-14 * scale[:, 0])
    assert np.array_equal(portable.matvec(A, v), portable.matmul(A, v[:, None])[:, 0])
    assert np.array_equal(portable.matTvec(B, B[:, 1]), portable.matvec(B.T.copy(), B[:, 1]))
    assert np.array_equal(portable.rowdot(A, A), np.array([portable.dot(r, r) for r in A]))


def test_small_solves_against_numpy():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(3, 3)) + 3.0 * np.eye(3)
    b = rng.normal(size=3)
    np.testing.assert_allclose(portable.inv3(M) @ M, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(portable.solve3(M, b), np.linalg.solve(M, b), rtol=1e-13)
    P = rng.normal(size=(3, 4))  # a wheel geometry (3 x n, full row rank)
    np.testing.assert_allclose(portable.pinv_rows(P), np.linalg.pinv(P), atol=1e-13)
    # A zero pivot in the first column is taken by partial pivoting, not divided by.
    perm = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    assert portable.solve3(perm, np.array([1.0, 2.0, 4.0])).tolist() == [2.0, 1.0, 2.0]
    for f, args in ((portable.inv3, (np.ones((3, 3)),)), (portable.solve3, (np.ones((3, 3)), b))):
        with pytest.raises(ValueError, match="singular"):
            f(*args)
    with pytest.raises(ValueError, match="shapes"):
        portable.matmul(np.ones((2, 3)), np.ones((2, 3)))


def test_nnls_is_scipys_on_the_thruster_geometry():
    """Lawson-Hanson in portable arithmetic gives scipy.optimize.nnls's solution on the flight
    software's problem (the desaturation's thrusters, 6 x 12), to rounding."""
    from scipy.optimize import nnls

    from awareness.onboard.allocation import ThrusterAllocator
    from sim.scenario import design_of

    d = design_of(default_scenario()).thrusters
    M = ThrusterAllocator(d.positions_b_m, d.directions_b, d.max_thrust_n)._M
    rng = np.random.default_rng(11)
    for _ in range(300):
        b = np.concatenate([rng.normal(size=3) * 1e-3, np.zeros(3)])
        x, r = portable.nnls(M, b)
        x_ref, r_ref = nnls(M, b)
        assert np.all(x >= 0.0)
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * np.abs(x_ref).max())
        assert r == pytest.approx(r_ref, abs=1e-15)
    with pytest.raises(ValueError, match="positive definite"):
        portable.cholesky_solve(np.zeros((2, 2)), np.ones(2))


@given(arrays(float, (2, 2), elements=st.floats(-10, 10)), st.booleans())
def test_sqrt_psd2_factors_like_eigh(M, singular):
    P = M @ M.T
    if singular:
        P = np.outer(M[0], M[0])
    U = portable.sqrt_psd2(P)
    np.testing.assert_allclose(U.T @ U, P, atol=1e-12 * (1.0 + np.abs(P).max()))
    lam = np.linalg.eigvalsh(P)  # rows in eigh's order: ascending eigenvalue
    np.testing.assert_allclose(
        np.sum(U * U, axis=1), np.clip(lam, 0, None), atol=1e-12 * (1 + lam.max())
    )


def test_elementwise_functions_are_libm():
    x = np.linspace(-7.0, 7.0, 60).reshape(3, 20)
    assert portable.cos(x).shape == x.shape
    assert portable.cos(x).ravel().tolist() == [math.cos(t) for t in x.ravel().tolist()]
    assert portable.sin(x).ravel().tolist() == [math.sin(t) for t in x.ravel().tolist()]
    y = x[::-1]
    assert portable.arctan2(y, x).ravel().tolist() == [
        math.atan2(a, b) for a, b in zip(y.ravel().tolist(), x.ravel().tolist(), strict=True)
    ]
    c = np.clip(x / 7.0, -1.0, 1.0)
    assert portable.arccos(c).ravel().tolist() == [math.acos(t) for t in c.ravel().tolist()]
    assert portable.exp(x).ravel().tolist() == [math.exp(t) for t in x.ravel().tolist()]
    assert portable.expm1(x).ravel().tolist() == [math.expm1(t) for t in x.ravel().tolist()]
    assert portable.log(np.array([0.0, 1.0, math.e, -1.0])).tolist()[:3] == [-math.inf, 0.0, 1.0]
    assert math.isnan(portable.log(np.array([-1.0]))[0])


# --- bit-identity with OpenBLAS's and numpy's CPU-specific paths forced down ---------------------

CASES = {"truth": {"knowledge": None, "with_sensors": False}, "perfect": {"knowledge": "perfect"}}
DURATION_S = 1800.0


@functools.cache
def _here(case: str) -> dict[str, np.ndarray]:
    rec = simulate(undispersed(default_scenario()), duration_s=DURATION_S, **CASES[case])
    return rec.table


@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(forced_variants()) or ["none"])
def test_records_are_bit_identical_with_the_cpu_specific_paths_forced_down(variant, tmp_path):
    variants = forced_variants()
    if variant not in variants:
        pytest.skip("no other OpenBLAS kernels or numpy dispatch level to force on this machine")
    if variants[variant].get("OPENBLAS_CORETYPE") == os.environ.get("OPENBLAS_CORETYPE"):
        pytest.skip(f"this process already runs {variant}'s kernels")
    for case, kw in CASES.items():
        theirs, child = run_in_child(variants[variant], timeout_s=600, duration_s=DURATION_S, **kw)
        # The child did run on other code paths (else this test would prove nothing).
        if "OPENBLAS_CORETYPE" in variants[variant]:  # (OpenBLAS may name it otherwise)
            assert child["openblas_core"] != platform_info()["openblas_core"]
        if "NPY_DISABLE_CPU_FEATURES" in variants[variant]:
            assert child["numpy_cpu_level"] == "baseline"
        assert child["bits_key"] != platform_info()["bits_key"]
        ours = _here(case)
        assert set(theirs) == set(ours)
        differ = [k for k in ours if not np.array_equal(ours[k], theirs[k], equal_nan=True)]
        assert not differ, f"{case}: {len(differ)} columns differ under {variant}: {differ[:8]}"


# --- no call in the executed code that reaches BLAS or numpy's dispatched functions -------------

#: numpy's float64 functions with CPU-specific implementations (numpy.lib.introspect.opt_func_info:
#: an X86_V3 or X86_V4 target besides the baseline) that are not exact.
DISPATCHED = frozenset(
    "sin cos tan arcsin arccos arctan arctan2 sinh cosh tanh arcsinh arccosh arctanh exp exp2 "
    "expm1 log log2 log10 log1p power cbrt float_power".split()
)
#: Functions that call BLAS (or a LAPACK routine on top of it).
BLAS = frozenset("dot vdot inner matmul tensordot einsum polyfit cov corrcoef".split())
LINALG = frozenset("norm inv solve pinv lstsq det slogdet eig eigh svd qr multi_dot".split())
#: Paths exempt, and why: the estimators still run on BLAS (README, "Reproducibility"); the
#: stochastic link model (estimation/link.py), which the flight software plans with, is not.
EXEMPT = tuple(
    f"awareness/onboard/estimation/{m}.py"
    for m in ("core", "orbit", "attitude", "battery", "knowledge")
)


def _np_attr(node: ast.AST) -> str | None:
    """``name`` for ``np.name`` / ``numpy.name``, ``linalg.name`` for ``np.linalg.name``."""
    if not isinstance(node, ast.Attribute):
        return None
    v = node.value
    if isinstance(v, ast.Name) and v.id in ("np", "numpy"):
        return node.attr
    if isinstance(v, ast.Attribute) and v.attr == "linalg" and _np_attr(v) == "linalg":
        return f"linalg.{node.attr}"
    return None


def _root(node: ast.AST) -> str | None:
    """The name an attribute chain starts from (``stats`` for ``stats.norm.pdf``)."""
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def _portable(call: ast.Call) -> bool:
    v = call.func.value
    return isinstance(v, ast.Name) and v.id == "portable"


def offending_lines(source: str) -> dict[int, str]:
    """Line -> what reaches BLAS or a dispatched numpy function, for each such construct
    (every line it spans)."""
    found: dict[int, str] = {}

    def mark(node: ast.AST, what: str) -> None:
        for line in range(node.lineno, (node.end_lineno or node.lineno) + 1):
            found.setdefault(line, what)

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.MatMult):
            mark(node, "@ (BLAS)")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            name = _np_attr(node.func)
            if name in DISPATCHED:
                mark(node, f"np.{name} (CPU-dispatched)")
            elif name in BLAS or (name is None and node.func.attr == "dot" and not _portable(node)):
                mark(node, f"{name or '.dot'} (BLAS)")
            elif name and name.startswith("linalg."):
                fn = name.split(".", 1)[1]
                axis = any(k.arg == "axis" for k in node.keywords)
                if fn in LINALG and not (fn == "norm" and axis):  # a norm along an axis: sums
                    mark(node, f"np.{name} (BLAS/LAPACK)")
            elif _root(node.func) in ("stats", "linalg"):  # scipy.stats, scipy.linalg
                mark(node, "scipy.stats or scipy.linalg (numpy's dispatched functions, LAPACK)")
    return found


def test_the_checker_finds_what_it_looks_for():
    src = (
        "a = R @ v\nb = np.sin(x)\nc = x.dot(y)\nd = np.linalg.norm(v)\n"
        "e = np.linalg.norm(V, axis=1)\nf = math.sin(x)\ng = np.einsum('i,i', x, y)\n"
        "h = np.linalg.inv(M)\nk = stats.norm.pdf(z)\nm = np.sqrt(x)\nn = np.linalg.eigvalsh(M)\n"
    )
    found = offending_lines(src)
    assert sorted(found) == [1, 2, 3, 4, 7, 8, 9]


def _rare_flight_software_paths(sc) -> None:
    """What the flight software does a few times a day, which a short run does not reach: plan
    a pass's downlink rate (as FlightSoftware._plan_link_rate) and allocate a desaturation's
    thrusters."""
    from awareness.onboard.allocation import ThrusterAllocator
    from awareness.onboard.estimation import link as L
    from sim.models import comms as C
    from sim.scenario import design_of

    d = design_of(sc)
    for method in ("unscented", "linear"):
        dist = L.cn0_distribution(
            d.link, 2.5e11, 1e-4 * np.eye(3), d.antenna.boresight_b, method=method
        )
        L.plan_downlink_rate(
            dist,
            d.link,
            frame_bits=C.CCSDS_FRAME_BITS,
            rtt_s=L.round_trip_light_time_s(2.5e11),
            window=C.GO_BACK_N_WINDOW,
            p_required=0.99,
        )
    t = d.thrusters
    ThrusterAllocator(t.positions_b_m, t.directions_b, t.max_thrust_n).allocate([1e-4, -2e-4, 0.0])


def test_a_run_executes_no_call_that_reaches_blas_or_dispatched_numpy():
    executed: set[tuple[str, int]] = set()
    roots = tuple(str(ROOT / p) + os.sep for p in ("sim", "awareness", "faults"))

    def tracer(frame, event, arg):
        if not frame.f_code.co_filename.startswith(roots):
            return None

        def lines(frame, event, arg):
            if event == "line":
                executed.add((frame.f_code.co_filename, frame.f_lineno))
            return lines

        return lines

    sc = undispersed(default_scenario())
    old = sys.gettrace()
    sys.settrace(tracer)
    try:
        simulate(sc, duration_s=1200.0, knowledge=None, with_sensors=False)
        simulate(sc, duration_s=1200.0, knowledge="perfect")
        _rare_flight_software_paths(sc)
    finally:
        sys.settrace(old)
    assert len(executed) > 1000  # the tracer saw the run
    problems = []
    by_file: dict[str, set[int]] = {}
    for f, line in executed:
        by_file.setdefault(f, set()).add(line)
    for f, lines in sorted(by_file.items()):
        rel = Path(f).relative_to(ROOT).as_posix()
        if rel.startswith(EXEMPT):
            continue
        bad = offending_lines(Path(f).read_text())
        problems += [f"{rel}:{n}: {bad[n]}" for n in sorted(lines & bad.keys())]
    assert not problems, "\n".join(problems)

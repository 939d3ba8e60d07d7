"""Plants against independent implementations: scipy, python-control, solve_ivp."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

import control
from conftest import AIRCRAFT
from flightmfsmc.discretize import zoh
from flightmfsmc.plants.example_mimo import Example335, MatrixEntry
from flightmfsmc.plants.examples import Example331, Example332, Example333, InputGain
from flightmfsmc.plants.linear import LinearPlant, load_linear_model

MODEL = load_linear_model(AIRCRAFT / "thesis_lateral.toml")


def _plant(dt=0.001):
    m = MODEL
    return LinearPlant(m["A"], m["B"], m["C"], m["D"], dt, m["states"], m["inputs"], m["outputs"])


@pytest.mark.parametrize("dt", [1e-3, 1e-2, 0.05])
def test_zoh_matches_scipy_cont2discrete(dt):
    Ad, Bd = zoh(MODEL["A"], MODEL["B"], dt)
    Ad2, Bd2, *_ = cont2discrete((MODEL["A"], MODEL["B"], MODEL["C"], MODEL["D"]), dt, method="zoh")
    # both are one matrix exponential; agreement to round-off of entries of size <= 37
    np.testing.assert_allclose(Ad, Ad2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd2, rtol=0, atol=1e-12)


def test_zoh_memo_returns_fresh_copies_of_the_first_result():
    """A repeated ZOH comes from the memo: the bits of ``expm`` of the Van Loan matrix (the oracle, computed here
    with scipy directly; exact, as a memo hit is a copy), in new arrays each time, so that a caller writing into
    its result changes no later call's.  Catches a memo that hands out its own arrays, and one keyed so loosely
    that another ``dt`` or another ``B`` hits an old entry."""
    from scipy.linalg import expm

    from flightmfsmc import discretize

    A, B = np.array(MODEL["A"], dtype=float), np.array(MODEL["B"], dtype=float)
    n, m = B.shape

    def oracle(A, B, dt):
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:] = A, B
        with discretize.one_blas_thread():
            E = expm(M * dt)
        return E[:n, :n], E[:n, n:]

    first = zoh(A, B, 0.002)
    first[0][:] = 7.0                   # the caller writes into its result
    first[1][:] = 7.0
    again = zoh(A, B, 0.002)
    for ours, ref in zip(again, oracle(A, B, 0.002)):
        assert ours.tobytes() == ref.tobytes()
    assert again[0] is not zoh(A, B, 0.002)[0]
    for ours, ref in zip(zoh(A, B, 0.004), oracle(A, B, 0.004)):      # another dt
        assert ours.tobytes() == ref.tobytes()
    B2 = B.copy()
    B2[1, 0] *= 1.5
    for ours, ref in zip(zoh(A, B2, 0.002), oracle(A, B2, 0.002)):    # another B
        assert ours.tobytes() == ref.tobytes()


def test_zoh_memo_is_bounded():
    """The memo never holds more than ``ZOH_MEMO_SIZE`` entries (a sweep of 10,000 models would otherwise keep
    them all); after it was emptied a result is computed again, the same bits (oracle: the first result)."""
    from flightmfsmc import discretize

    A = np.array(MODEL["A"], dtype=float)
    ref = zoh(A, MODEL["B"], 0.001)
    for i in range(discretize.ZOH_MEMO_SIZE + 5):
        zoh(A, np.full((4, 2), 1.0 + i), 0.001)
        assert discretize._zoh_kept.cache_info().currsize <= discretize.ZOH_MEMO_SIZE
    for ours, r in zip(zoh(A, MODEL["B"], 0.001), ref):
        assert ours.tobytes() == r.tobytes()


_SPIN_PROBE = r"""
import json, time
import numpy as np
from scipy.linalg import expm
from flightmfsmc.discretize import zoh

A = np.array([[-0.2, 0.06, -1.0, 0.05], [-29.5, -3.0, 0.02, 0.0], [6.2, -0.03, -0.42, 0.0], [0.0, 1.0, 0.06, 0.0]])
B = np.array([[-0.005, -0.03], [36.5, -8.1], [0.49, 2.8], [0.0, 0.0]])
M = np.zeros((6, 6))
M[:4, :4], M[:4, 4:] = A, B


def cpu_after(f):
    f()
    c0 = time.process_time()        # every thread of the process
    time.sleep(0.4)
    return time.process_time() - c0


if STACKED:                          # the batched engine's stacked ZOH of many models
    from flightmfsmc.batched.engine import _zoh_many

    As, Bs = [A * (1.0 + 0.01 * i) for i in range(50)], [B] * 50
    Ms = np.zeros((50, 6, 6))
    Ms[:, :4, :4], Ms[:, :4, 4:] = As, B
    ours = cpu_after(lambda: _zoh_many(As, Bs, 0.001))
    raw = cpu_after(lambda: expm(Ms * 0.001))
    E = expm(Ms * 0.001)
    same = all(a.tobytes() == E[i, :4, :4].tobytes() and b.tobytes() == E[i, :4, 4:].tobytes()
               for i, (a, b) in enumerate(_zoh_many(As, Bs, 0.001)))
else:
    ours = cpu_after(lambda: zoh(A, B, 0.001))
    raw = cpu_after(lambda: expm(M * 0.001))
    Ad, Bd = zoh(A, B, 0.001)
    E = expm(M * 0.001)             # threaded: the same bits (the limit changes where it runs, not what)
    same = Ad.tobytes() == E[:4, :4].tobytes() and Bd.tobytes() == E[:4, 4:].tobytes()
print(json.dumps([ours, raw, same]))
"""


@pytest.mark.parametrize("stacked", [False, True], ids=["zoh", "stacked"])
def test_zoh_leaves_no_blas_thread_spinning(stacked):
    """A ZOH of a few states runs its LAPACK calls on one BLAS thread: the process uses no CPU while its main
    thread sleeps after it.  Oracle: the process's CPU time over a 0.4 s sleep (a physical count), and, as
    the premise that lets the check fail, the same ``expm`` called directly, which wakes threaded OpenBLAS's
    workers and leaves them spinning (about 0.1 s of CPU on a 2-core machine).  Where the premise does not
    hold (one core, another BLAS, a thread count of 1 in the environment) the test is skipped: it could not
    tell the two apart.  Tolerance 0.02 s: the sleeping process's own bookkeeping is far below it.  The
    result is also checked bit for bit against the threaded ``expm`` (the limit must not change it).  Both
    the single ZOH and the batched engine's stacked one of 50 models."""
    import json
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    res = subprocess.run([sys.executable, "-c", f"STACKED = {stacked}\n" + _SPIN_PROBE], capture_output=True,
                         text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    ours, raw, same = json.loads(res.stdout)
    assert same, "the ZOH on one BLAS thread differs from the threaded expm"
    if raw < 0.03:
        pytest.skip(f"this machine's BLAS does not spin after a small expm ({raw:.3f} s of CPU)")
    assert ours < 0.02, (ours, raw)


def test_linear_plant_step_response_matches_control_forced_response():
    """A held (constant) input is exact for both ZOH and python-control's linear interpolation."""
    dt, n = 0.001, 3000
    p = _plant(dt)
    p.reset()
    u = [0.01, -0.02]
    ys = [p.step(u) for _ in range(n)]
    sys = control.ss(MODEL["A"], MODEL["B"], MODEL["C"], MODEL["D"])
    T = np.arange(n + 1) * dt
    resp = control.forced_response(sys, T=T, U=np.tile(np.array(u)[:, None], (1, n + 1)), X0=np.zeros(4))
    # outputs after each step are those at T[1:]; tolerance covers expm round-off over 3000 steps
    np.testing.assert_allclose(np.array(ys), resp.outputs[:, 1:].T, rtol=0, atol=1e-10)


def test_linear_plant_piecewise_constant_input_matches_discrete_forced_response():
    dt, n = 0.01, 500
    rng = np.random.default_rng(1)
    U = rng.normal(size=(2, n)) * 0.05
    p = _plant(dt)
    p.reset()
    ys = np.array([p.step(U[:, k]) for k in range(n)])
    dsys = control.c2d(control.ss(MODEL["A"], MODEL["B"], MODEL["C"], MODEL["D"]), dt, method="zoh")
    # the plant's output after step k uses x[k+1] and the input held over step k
    x = control.forced_response(dsys, T=np.arange(n + 1) * dt, U=np.hstack([U, U[:, -1:]]),
                                return_x=True).states
    expect = (MODEL["C"] @ x[:, 1:] + MODEL["D"] @ U).T
    np.testing.assert_allclose(ys, expect, rtol=0, atol=1e-11)


def test_linear_plant_reset_recreates_state():
    p = _plant()
    y0 = p.reset()
    for _ in range(10):
        p.step([0.1, 0.0])
    assert p.reset() == y0 and p.x == [0.0] * 4 and p.k == 0


def test_linear_plant_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"B must have shape \(2, 1\)"):
        LinearPlant(np.eye(2), np.ones((3, 1)), np.eye(2), np.zeros((2, 1)), 0.01, ["a_m", "b_m"], ["u_rad"],
                    ["a_m", "b_m"])


# The thesis's equations written here in plain Python, independently of the compiled ones the plant classes
# step (flightmfsmc.kernels.examples); b(t) of InputGain(low, high) at w = 1 is (high - low)/2 sin t + (high +
# low)/2, of MatrixEntry(b0, amp, w) b0 + amp sin(w t).
def _rhs_331(t, x, u):
    p, v = x
    return [v, -3.0 * p * v - 5.0 * p * p + (2.0 * math.sin(t) + 3.0) * u[0]]


def _rhs_332(t, x, u):
    x1, v1, x2, v2 = x
    return [v1, -x1 * x2 + 3.0 * v1 - 4.0 * x2 ** 3 + 5.0 * u[0],
            v2, -4.0 * v2 * x1 - x1 * x1 - 7.0 * x2 + (1.0 * math.sin(t) + 3.0) * u[1]]


def _rhs_333(t, x, u):
    return [-7.0 * x[0] - 5.0 * x[0] ** 3 + (0.45 * math.sin(t) + 0.55) * u[0]]


def _rhs_335(t, x, u):
    x1, v1, x2, v2 = x
    b = [1.0 * math.sin(3.0 * t) + b0 for b0 in (6.0, 4.0, 2.0, 3.0)]
    a1, a2 = 0.5 * math.sin(t) + 1.5, 5.0
    return [v1, -a1 * v1 * v1 * math.cos(3.0 * x1) * x2 + b[0] * u[0] + b[1] * u[1],
            v2, -a2 * v2 * v2 * x2 * v1 + b[2] * u[0] + b[3] * u[1]]


def _example_335(dt, x0, substeps=1):
    return Example335(dt, [MatrixEntry(b0, 1.0, 3.0) for b0 in (6.0, 4.0, 2.0, 3.0)], x0,
                      InputGain(low=1.0, high=2.0), InputGain(value=5.0), substeps=substeps)


EXAMPLES = [
    (Example331, [0.1, 1.5707963267948966], [0.7], [InputGain(low=1.0, high=5.0)], _rhs_331),
    (Example332, [0.0, 1.57, 0.2, 0.78], [0.3, -0.2], [InputGain(value=5.0), InputGain(low=2.0, high=4.0)],
     _rhs_332),
    (Example333, [0.5], [2.0], [InputGain(low=0.1, high=1.0)], _rhs_333),
    (None, [0.0, 1.5707963267948966, 1.0, 0.0], [0.4, -0.3], None, _rhs_335),
]


def _make(cls, dt, gains, x0, substeps=1):
    return _example_335(dt, x0, substeps) if cls is None else cls(dt, gains, x0, substeps=substeps)


@pytest.mark.parametrize("cls,x0,u,gains,rhs", EXAMPLES, ids=["331", "332", "333", "335"])
def test_example_plants_match_solve_ivp(cls, x0, u, gains, rhs):
    """RK4 with the input held against an adaptive integrator at tight tolerance, on the equations above."""
    dt, n = 0.001, 500   # 0.5 s: the open-loop 3.3.2 system escapes to infinity within a few seconds
    p = _make(cls, dt, gains, x0)
    p.reset()
    for _ in range(n):
        y = p.step(u)
    sol = solve_ivp(lambda t, x: rhs(t, list(x), u), (0.0, n * dt), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    # RK4 global error ~ (dt)^4 * C, about 1e-12 here; 1e-9 leaves room for the adaptive solver
    np.testing.assert_allclose(p.x, sol.y[:, -1], rtol=0, atol=1e-9)
    assert len(y) == len(p.output_names)


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("cls,x0,u,gains,rhs", EXAMPLES, ids=["331", "332", "333", "335"])
def test_example_plants_are_an_rk4_written_here_of_the_equations_bit_for_bit(cls, x0, u, gains, rhs, substeps):
    """The compiled step against classical RK4 written here over the plain-Python equations, in the order of
    the plant classes before they were compiled: states and outputs bit for bit over 300 steps with an input
    that changes every step (the logs of the thesis cases stayed as they were).  Outputs: the states, then
    each acceleration (or rate derivative) at the end of the step."""
    dt = 0.002
    p = _make(cls, dt, gains, x0, substeps)
    p.reset()
    x, t, h = list(x0), 0.0, dt / substeps
    n = len(x)
    for k in range(300):
        d = [v * math.cos(0.05 * k) for v in u]
        for _ in range(substeps):
            k1 = rhs(t, x, d)
            k2 = rhs(t + 0.5 * h, [x[i] + 0.5 * h * k1[i] for i in range(n)], d)
            k3 = rhs(t + 0.5 * h, [x[i] + 0.5 * h * k2[i] for i in range(n)], d)
            k4 = rhs(t + h, [x[i] + h * k3[i] for i in range(n)], d)
            x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(n)]
            t += h
        t = (k + 1) * dt
        f = rhs(t, x, d)
        want = [x[0], f[0]] if n == 1 else [x[0], x[1], f[1]] if n == 2 else [x[0], x[1], f[1], x[2], x[3], f[3]]
        got = p.step(d)
        assert got == want and p.x == x, k
    # the logged gain of the last input on the last derivative: that derivative at x = 0 under a unit input
    assert p.input_gain(p.output_names[-1], p.input_names[-1], t) == rhs(t, [0.0] * n, [0.0] * (len(u) - 1) + [1.0])[-1]


def test_an_example_plant_of_an_unknown_system_is_refused():
    class Mine(Example331):
        kind = 0

    with pytest.raises(TypeError, match="kind must be one of the compiled example systems"):
        Mine(0.01, [InputGain(value=1.0)], [0.0, 0.0])


def test_varying_gain_is_the_thesis_sine():
    g = InputGain(low=1.0, high=5.0)
    t = np.linspace(0, 10, 101)
    np.testing.assert_allclose([g(tt) for tt in t], 2.0 * np.sin(t) + 3.0, rtol=0, atol=1e-15)
    assert min(g(tt) for tt in np.linspace(0, 7, 7001)) == pytest.approx(1.0, abs=1e-6)


def test_unrolled_outputs_with_coefficients_ending_in_one():
    # 11.0, -21.0, 1.0 and -1.0 once broke the unrolled source ('1.0 * ' was stripped inside '11.0 * ')
    from flightmfsmc.plants.linear import LinearPlant

    C = [[11.0, -21.0], [1.0, -1.0]]
    plant = LinearPlant([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.5]], C, [[0.0], [0.0]], 0.01,
                        ["a_nd", "b_nd"], ["u_nd"], ["y1_nd", "y2_nd"], x0=[0.3, -0.7])
    y0 = plant.reset()
    assert y0 == [11.0 * 0.3 - 21.0 * -0.7, 0.3 - -0.7]   # oracle: C x0 in plain arithmetic


def test_an_example_plants_compiled_form_holds_copies():
    """The loop steps its own copy of the state: the form taken at reset keeps x0 while the plant steps on, and
    changing the form's arrays leaves the plant as it was."""
    p = Example331(0.01, [InputGain(low=1.0, high=5.0)], [0.1, 0.2])
    f = p.compiled_form()
    y = p.step([0.5])
    assert f.x.tolist() == [0.1, 0.2] and p.x != [0.1, 0.2]
    f.par[:] = 0.0
    f.x[:] = 9.0
    p.reset()
    assert p.step([0.5]) == y

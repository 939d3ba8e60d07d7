"""Fuzz: the compiled law steps behave as the plain-Python code they replaced on any floats.

Hypothesis draws short sequences of law inputs from all of float64 -- nan, both infinities, both
zeros, subnormals, the extremes -- for the MIMO MFSMC law (every option variant of
``tests/test_mimo_kernel.py``), PID and SMC.  Oracle: the code before the kernels (the ``Old*``
classes of ``tests/test_mimo_kernel.py`` and ``tests/test_baseline_kernels.py``).  Per step both
must give the same outcome: the same commands, diagnostics and state bit for bit (every ``nan``
counted as equal to every ``nan``: its payload is not part of the contract), or the same exception
type (a constant boundary layer at zero under ``sat(s/phi)``), after which the sequence ends.
Tolerance: none.
The old MIMO code mixed numpy scalars into its lists (``beta_ii``), which warn on overflow where
Python floats do not; the values are the same IEEE results, so those warnings are ignored here.
"""
import math

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from conftest import float_bits  # noqa: E402
from test_baseline_kernels import PID_CASES, SMC_CASES, OldPidLaw, OldSmcLaw  # noqa: E402
from test_mimo_kernel import BL, BU, CASES as MIMO_CASES, OldMimoLaw  # noqa: E402

from flightmfsmc.controllers.mfsmc_mimo import MimoMfsmcLaw  # noqa: E402
from flightmfsmc.controllers.pid import PidLaw  # noqa: E402
from flightmfsmc.controllers.smc import SmcLaw  # noqa: E402

DT = 0.001
FLOATS = st.one_of(st.floats(width=64), st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e308, -1e308, math.inf,
                                                        -math.inf, math.nan, 1.0, -1.0]))
SETTINGS = settings(max_examples=max(1, settings().max_examples // 4))


def _outcome(fn, *args):
    try:
        return "ok", float_bits(fn(*args))
    except ArithmeticError as exc:          # ZeroDivisionError, as the plain Python raised it
        return "raise", type(exc).__name__


def _state(law):
    return float_bits(law.diag), float_bits(list(law.phi) + list(law.e_int) + list(law.u1) + list(law.u2))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@SETTINGS
@given(case=st.sampled_from(range(len(MIMO_CASES))),
       steps=st.lists(st.lists(FLOATS, min_size=14, max_size=14), min_size=1, max_size=6),
       zero_layer=st.booleans())
def test_mimo_kernel_matches_the_code_before_it_on_any_floats(case, steps, zero_layer):
    kw = dict(MIMO_CASES[case], lam=[20.0, 10.0], eta=[4.0, 1.5], sigma_u=0.3)
    new, old = MimoMfsmcLaw(DT, BU, BL, **kw), OldMimoLaw(DT, BU, BL, **kw)
    if zero_layer and kw.get("boundary_layer") == "constant":
        # a constant layer at exactly zero (a Python float in the old code, which raised): both must raise;
        # a varying one differs on purpose (the old code divided by a numpy scalar), see test_mimo_kernel.py
        new.state[4, 0] = 0.0
        old.phi[0] = 0.0
    for v in steps:
        args = [v[2 * i:2 * i + 2] for i in range(7)]
        a, b = _outcome(new.update, *args), _outcome(old.update, *args)
        assert a == b
        if a[0] == "raise":
            break
        assert _state(new) == _state(old)


@SETTINGS
@given(case=st.sampled_from(range(len(PID_CASES))),
       steps=st.lists(st.lists(FLOATS, min_size=3, max_size=3), min_size=1, max_size=8))
def test_pid_kernel_matches_the_code_before_it_on_any_floats(case, steps):
    new, old = PidLaw(DT, **PID_CASES[case]), OldPidLaw(DT, **PID_CASES[case])
    for v in steps:
        assert _outcome(new.update, *v) == _outcome(old.update, *v)
        assert float_bits(new.diag) == float_bits(old.diag)
        assert float_bits([new.I, new.D, new.y_prev]) == float_bits([old.I, old.D, old.y_prev])


@SETTINGS
@given(case=st.sampled_from(range(len(SMC_CASES))),
       steps=st.lists(st.lists(FLOATS, min_size=8, max_size=8), min_size=1, max_size=8))
def test_smc_kernel_matches_the_code_before_it_on_any_floats(case, steps):
    kw = SMC_CASES[case]
    new, old = SmcLaw(DT, **kw), OldSmcLaw(DT, **kw)
    n = len(kw["f"])
    for v in steps:
        args = (v[0], v[1], v[2:2 + n], v[5], v[6], v[7])
        assert _outcome(new.update, *args) == _outcome(old.update, *args)
        assert float_bits(new.diag) == float_bits(old.diag)
        assert float_bits([new.e_int]) == float_bits([old.e_int])

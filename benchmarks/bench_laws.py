"""Cost of one controller step of every law: the compiled kernel beside the plain Python it replaced.

For each law the per-step loop calls (JSBSim runs, every controller the compiled closed loop does
not run), times one ``update`` (and the diagnostics the loop reads every step) of the class users
see, which calls its compiled step in :mod:`flightmfsmc.kernels`, beside the plain-Python or
numpy code before the kernel.  The old code is the tests' oracle of each kernel (``tests/``: the
same classes that check the kernels bit for bit, or for the RLS to rounding), imported from there,
so this script compares exactly what the tests compare.  Both run on the same random samples,
interleaved over the repeats (machine-speed drift hits both alike); the median is printed with the
ratio.  Laws: the MIMO MFSMC law (2 channels), PID, the model-based SMC, LQR, INDI and the
incremental RLS of the online identification (1 output; 2 outputs with 4 state regressors).

Usage: ``python benchmarks/bench_laws.py [--repeats 5] [--steps 20000]``
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_baseline_kernels import (MEAS, SPECS, OldIndiUpdate, OldLqrUpdate, OldPidLaw,  # noqa: E402
                                   OldSmcLaw)
from test_mimo_kernel import OldMimoLaw  # noqa: E402
from test_rls_kernel import OldRLS  # noqa: E402

from flightmfsmc.controllers.indi import IndiController  # noqa: E402
from flightmfsmc.controllers.lqr import LqrController  # noqa: E402
from flightmfsmc.controllers.mfsmc_mimo import MimoMfsmcLaw  # noqa: E402
from flightmfsmc.controllers.pid import PidLaw  # noqa: E402
from flightmfsmc.controllers.smc import SmcLaw  # noqa: E402
from flightmfsmc.identification import IncrementalRLS  # noqa: E402

DT = 0.001


def _cases(n, rng):
    """(name, new object, old object, call(obj, sample), samples)."""
    out = []
    Bu, Bl = [[7.0, 5.0], [3.0, 4.0]], [[5.0, 3.0], [1.0, 2.0]]
    kw = dict(lam=[20.0, 10.0], eta=[4.0, 1.5])
    s = [[list(r) for r in rng.normal(size=(7, 2))] for _ in range(n)]
    out.append(("MIMO MFSMC (2 ch)", MimoMfsmcLaw(DT, Bu, Bl, **kw), OldMimoLaw(DT, Bu, Bl, **kw),
                lambda o, a: (o.update(*a), o.diag), s))
    pkw = dict(K_p=2.0, K_i=8.0, K_d=0.1, limit=0.4)
    s = rng.normal(size=(n, 3)).tolist()
    out.append(("PID (1 ch)", PidLaw(DT, **pkw), OldPidLaw(DT, **pkw), lambda o, a: (o.update(*a), o.diag), s))
    f = [-1.2, 0.4, 0.3]
    s = [(a[0], a[1], a[2:5], a[5], a[6], 0.1) for a in rng.normal(size=(n, 7)).tolist()]
    out.append(("SMC (1 ch)", SmcLaw(DT, f), OldSmcLaw(DT, f), lambda o, a: (o.update(*a), o.diag), s))
    design = {"K_z": rng.normal(size=(2, 5)), "K_i": rng.normal(size=(2, 2)), "F": rng.normal(size=(2, 2))}
    lqr = LqrController(DT, SPECS, MEAS, design, ["beta_rad", "p_radps", "r_radps", "phi_rad", "da_rad"],
                        [3.0, -1.5])
    s = [(rng.normal(size=len(MEAS)).tolist(), rng.normal(size=(2, 3)).tolist()) for _ in range(n)]
    out.append(("LQR (2 ch)", lqr, OldLqrUpdate(lqr), lambda o, a: (o.update(*a), o.diagnostics()), s))
    B0 = [[20.0, -3.0], [1.5, -8.0]]
    indi = IndiController(DT, SPECS, MEAS, B0, [8.8, 5.0], [29.0, 3.0])
    out.append(("INDI (2 ch)", indi, OldIndiUpdate(indi, B0), lambda o, a: (o.update(*a), o.diagnostics()), s))
    for m, ns in ((1, 0), (2, 4)):
        rls = IncrementalRLS(0.005, np.eye(m) * 2.0, n_states=ns)
        s = [(rng.normal(size=m).tolist(), rng.normal(size=m).tolist(), rng.normal(size=ns).tolist())
             for _ in range(n)]
        out.append((f"RLS ({m} out, {ns} states)", rls, OldRLS(rls), lambda o, a: (o.update(*a), o.diagnostics()),
                    s))
    return out


def _time(obj, call, samples):
    t = time.perf_counter()
    for a in samples:
        call(obj, a)
    return (time.perf_counter() - t) / len(samples)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    cases = _cases(args.steps, rng)
    print(f"one update with its diagnostics, median of {args.repeats} x {args.steps} steps (wall time):")
    for name, new, old, call, samples in cases:
        for a in samples[:200]:            # the kernels loaded (numba cache) or compiled before the clock
            call(new, a)
            call(old, a)
        t_new, t_old = [], []
        for _ in range(args.repeats):
            t_old.append(_time(old, call, samples))
            t_new.append(_time(new, call, samples))
        a, b = statistics.median(t_old) * 1e6, statistics.median(t_new) * 1e6
        print(f"  {name:24s} before {a:7.2f} us   compiled {b:7.2f} us   speed-up {a / b:5.2f}x")


if __name__ == "__main__":
    main()

"""Shared paths for the tests, and the single-run oracle of the batched engine's tests."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
THESIS = SCENARIOS / "thesis"
AIRCRAFT = ROOT / "aircraft"


@pytest.fixture
def thesis_dir():
    return THESIS


def single_run_scaled(scenario, overrides=(), scale=None):
    """The single-run loop on ``scenario`` with its linear plant's B scaled elementwise by ``scale``.

    The oracle of the batched engine (tests/test_sweep.py, tests/test_batched_speed_parity.py):
    ``(RunResult, summary)``.
    """
    from flightmfsmc import scenario as scn
    from flightmfsmc.plants.linear import scale_input_matrices
    from flightmfsmc.metrics import summarize
    from flightmfsmc.plants.linear import LinearPlant
    from flightmfsmc.simulation import simulate

    cfg, path = scn.load(scenario, list(overrides))
    setup = scn.build(cfg, path)
    if scale is not None:
        p = setup.plant
        B, D = scale_input_matrices(p.A, p.B, p.C, p.D, scale, p.state_names, p.output_names)
        setup.plant = LinearPlant(p.A, B, p.C, D, p.dt, p.state_names, p.input_names, p.output_names, x0=p.x0)
    run = cfg["run"]
    res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, run["t_final_s"],
                   controller_every=run["controller_every"], max_abs_output=run["max_abs_output"],
                   max_abs_command=run["max_abs_command"], seed=run["seed"])
    return res, summarize(res, setup)


try:      # the fuzz tests' budgets: "ci" by default, "long" with --hypothesis-profile long (ten times as many)
    from hypothesis import HealthCheck, settings as _hyp_settings

    _quiet = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
    _hyp_settings.register_profile("ci", max_examples=1000, deadline=None, derandomize=True,
                                   suppress_health_check=_quiet, print_blob=True)
    _hyp_settings.register_profile("long", max_examples=10000, deadline=None, suppress_health_check=_quiet,
                                   print_blob=True)
    _hyp_settings.load_profile("ci")
except ImportError:
    pass


def closed_form_inverse(B):
    """The inverse of a 1 x 1 or 2 x 2 list of rows, plain Python: ``1/a``; ``[[d, -b], [-c, a]] / (a d - b c)``."""
    if len(B) == 1:
        return [[1.0 / B[0][0]]]
    (a, b), (c, d) = B
    det = a * d - b * c
    return [[d / det, -b / det], [-c / det, a / det]]


def assert_summaries_close(a, b, path=""):
    """Two summaries equal, floats within 1e-12 relative (metrics streamed a chunk at a time sum in
    another order than metrics over the whole log: the same additions), keys in the same order."""
    import pytest

    if isinstance(a, dict):
        assert list(a) == list(b), path         # the same keys in the same order (summary.json's layout)
        for k in a:
            assert_summaries_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-300), path
    else:
        assert a == b, path


def assert_metrics_close(want, got, where=(), same_names=False):
    """Every channel metric of :data:`flightmfsmc.batched.METRICS` in summary ``want`` equal in ``got``,
    floats within 1e-10 relative (the batched engine's on-the-fly sums run in another order than numpy's),
    the rest exactly; ``same_names``: both summaries name the same metrics of that list."""
    import pytest

    from flightmfsmc.batched import METRICS

    for y_name, m in want["channels"].items():
        mb = got["channels"][y_name]
        if same_names:
            assert set(m) & set(METRICS) == set(mb) & set(METRICS), (*where, y_name)
        for key in set(m) & set(METRICS):
            v, w = m[key], mb[key]
            if isinstance(v, float) and isinstance(w, float):
                assert w == pytest.approx(v, rel=1e-10, abs=1e-300), (*where, y_name, key)
            else:
                assert v == w, (*where, y_name, key, v, w)


def float_bits(v):
    """The exact bits of a sequence of floats, every ``nan`` alike (its payload is no part of any contract
    here): ``(int64 views with nan as 0, nan mask)``, for bit-for-bit comparisons."""
    import numpy as np

    v = np.asarray(v, dtype=float)
    return np.where(np.isnan(v), 0, v.view(np.int64)).tolist(), np.isnan(v).tolist()

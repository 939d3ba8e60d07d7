"""Every shipped scenario that says ``meta.expect = "diverges"`` stops.

Oracle: the scenario files' own claim (``meta.expect``, resolved through
``extends``), which states what the thesis's printed settings do; the run must
end with status ``"stopped"`` by leaving a bound, not complete.  Every such file
shipped today diverges early (measured: 0.028 s to 0.27 s, the latest
ablation/3_3_4_roll_command1.toml at 0.266 s), so each runs with
``t_final_s = 1`` (a run that does not stop costs 1 s, not 10 or 60); a new
file that is only expected to diverge later must be listed in LATE with its
full time.
"""
import tomllib

import pytest

from conftest import SCENARIOS
from flightmfsmc.runner import run_scenario
from flightmfsmc.scenario import load

SHORT_S = 1.0
LATE = {}          # rel path -> t_final_s for a file that diverges only after SHORT_S (none today)


def _diverging():
    out = []
    for p in sorted(SCENARIOS.rglob("*.toml")):
        rel = p.relative_to(SCENARIOS)
        if rel.parts[0] in ("compare", "sweeps") or "compare" in tomllib.loads(p.read_text()):
            continue                 # comparison and sweep files are not scenarios
        if load(p)[0]["meta"]["expect"] == "diverges":
            out.append(rel.as_posix())
    return out


DIVERGING = _diverging()


def test_the_diverging_scenarios_are_found():
    # the printed settings of the thesis cases (*_as_printed) and the three memory-term ablations that diverge
    assert len(DIVERGING) >= 14, DIVERGING
    assert "thesis/3_3_4_yaw_as_printed.toml" in DIVERGING          # inherits expect through extends
    assert "thesis/ablation/3_3_4_roll_command1.toml" in DIVERGING


@pytest.mark.parametrize("rel", DIVERGING)
def test_scenario_expected_to_diverge_stops(rel):
    t_final = LATE.get(rel, SHORT_S)
    s = run_scenario(SCENARIOS / rel, [f"run.t_final_s={t_final}"], figures=False).summary
    assert s["status"] == "stopped", (rel, s["status"], s["channels"])
    assert 0.0 < s["t_stop_s"] < t_final
    assert "left the bound" in s["reason"] or "not finite" in s["reason"], s["reason"]

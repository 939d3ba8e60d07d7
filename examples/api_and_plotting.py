# %% [markdown]
# # The Python API: run a scenario, read its log, draw your own figure
#
# A jupytext percent-format notebook (`jupytext --to notebook api_and_plotting.py` makes an
# `.ipynb`; it also runs as a script). It flies the zero-tuning roll pulse of `scenarios/any/` on
# the thesis's linear model and on a JSBSim Cessna 172, reads both runs back and overlays them.

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flightmfsmc import read_run, run_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1] if "__file__" in globals() else Path.cwd().parent
OUT = Path("runs/examples")
scenario = ROOT / "scenarios/any/roll_step.toml"

# %% [markdown]
# `run_scenario` takes the same overrides as `flightmfsmc run --set`; the run directory holds
# `log.csv`, `meta.json` and `summary.json`.

# %%
runs = {}
for aircraft in ("thesis_lateral", "c172p"):
    out = run_scenario(scenario, [f"plant.aircraft={aircraft}"], out_dir=OUT / aircraft, figures=False)
    s = out.summary
    print(f"{aircraft}: {s['status']}, verdict {s['verdict']}, "
          f"p max error {s['channels']['p_radps']['max_error_pct']:.2f} %, "
          f"identified aileron effectiveness {s['zero_tuning']['channels']['aileron']['b_identified']:.4g}")
    runs[aircraft] = read_run(OUT / aircraft)[0]       # the log as written, read back

# %% [markdown]
# Units are in the column names (SI inside); convert only for people.

# %%
fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(6, 4.5))
for name, log in runs.items():
    ax1.plot(log["t_s"], np.degrees(log["p_radps"]), label=f"p, {name}")
    ax2.plot(log["t_s"], np.degrees(log["p_radps"] - log["p_radps_ref"]), label=name)
ax1.plot(log["t_s"], np.degrees(log["p_radps_ref"]), "k--", lw=0.8, label="reference")
ax1.set_ylabel("roll rate [deg/s]")
ax2.set_ylabel("error [deg/s]")
ax2.set_xlabel("t [s]")
ax1.legend(fontsize=7)
fig.tight_layout()
fig.savefig(OUT / "overlay.png", dpi=150)
print("wrote", OUT / "overlay.png")

# %% [markdown]
# # Reading a sweep
#
# A jupytext percent-format notebook. It runs a small sweep of the 3.3.4 roll step with the
# plant's B scaled by a log-uniform factor per entry (the shipped sweep, with 40 runs instead of
# 1000), then reads its table: the error against the factor on the aileron effectiveness.

# %%
import json
from pathlib import Path

import numpy as np
import pandas as pd

from flightmfsmc.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1] if "__file__" in globals() else Path.cwd().parent
OUT = Path("runs/examples/sweep")
text = (ROOT / "scenarios/sweeps/thesis_B_uncertainty.toml").read_text()
text = text.replace("runs = 1000", "runs = 40").replace('base = "../thesis/3_3_4_roll.toml"',
                                                      f'base = "{(ROOT / "scenarios/thesis/3_3_4_roll.toml").as_posix()}"')
OUT.mkdir(parents=True, exist_ok=True)
(OUT / "sweep.toml").write_text(text)
table = run_sweep(OUT / "sweep.toml", OUT, progress=False, figures=False)

# %% [markdown]
# One row per run: its parameters (`param.*`), status and per-channel metrics (`p_radps.*`).

# %%
print(table[["run", "status", "p_radps.max_error_pct", "r_radps.max_error_pct"]].describe())
# the factor matrix of each run, written as JSON text; entry [1][0] scales B[p, da]
factor = np.array([json.loads(v)[1][0] for v in table["param.plant.B_scale"]])
print(pd.DataFrame({"b_p factor": factor, "p max error %": table["p_radps.max_error_pct"]})
      .sort_values("b_p factor").to_string(index=False, float_format="%.3f"))

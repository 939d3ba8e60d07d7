# %% [markdown]
# # Comparing controllers on one scenario
#
# A jupytext percent-format notebook. The thesis's 3.3.4 roll step flown by its own MFSMC laws and
# by the INDI and PID baselines, each with its model exact and wrong by a factor 2 (the MFSMC
# laws' effectiveness bounds, the baselines' `model_scale`), as `flightmfsmc compare` does.

# %%
from pathlib import Path

import pandas as pd

from flightmfsmc.compare import run_variants, scenario_comparison

ROOT = Path(__file__).resolve().parents[1] if "__file__" in globals() else Path.cwd().parent
OUT = Path("runs/examples/compare")
cfg, spath = scenario_comparison(ROOT / "scenarios/thesis/3_3_4_roll.toml", ["mfsmc", "indi", "pid"],
                                 mismatch=[1.0, 2.0])
cfg["t_final_s"] = 4.0
rows, figures = run_variants(cfg, spath, OUT, progress=lambda line: None)

# %% [markdown]
# One row per controller, model factor and controlled output; `error_ratio` is the error over the
# same controller's at factor 1.

# %%
table = pd.DataFrame(rows)[["label", "model_factor", "output", "status", "max_error_pct", "error_ratio",
                            "chatter_index"]]
print(table.to_string(index=False, float_format="%.3f"))
print("figures:", ", ".join(p.name for p in figures))

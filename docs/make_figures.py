"""Draw the README's tracking figure: the thesis's 3.3.4 roll step and the JSBSim global5000 roll pulse.

Run from the repository root: ``python docs/make_figures.py`` (about 10 s); it writes
``docs/figures/tracking.png``. The fleet figure is ``fleet.png`` of ``flightmfsmc fleet``, copied.
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flightmfsmc import run_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = [("thesis lateral model, 3.3.4 roll step (scale-free: 20 rad/s)", "scenarios/thesis/3_3_4_roll.toml", False),
         ("JSBSim global5000, coordinated roll pulse 10 deg/s", "scenarios/jsbsim/global5000_roll_step.toml", True)]


def main(out=ROOT / "docs" / "figures" / "tracking.png"):
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 5.2), sharex="col")
    for j, (title, rel, deg) in enumerate(CASES):
        log = run_scenario(ROOT / rel).log
        k = np.degrees if deg else (lambda v: v)
        unit = "deg/s" if deg else "rad/s"
        for i, y in enumerate(("p_radps", "r_radps")):
            ax = axes[i, j]
            ax.plot(log["t_s"], k(log[f"{y}_ref"]), "k--", lw=1.2, label="desired")
            ax.plot(log["t_s"], k(log[y]), color="tab:blue", lw=1.0, label="MFSMC")
            ax.set_ylabel(f"{y[0]} [{unit}]")
            ax.grid(alpha=0.3)
        axes[0, j].set_title(title, fontsize=9)
        axes[0, j].legend(fontsize=8)
        axes[1, j].set_xlabel("t [s]")
    fig.suptitle("Roll-rate and yaw-rate tracking, two SISO MFSMC laws", fontsize=10)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    print("wrote", out)


if __name__ == "__main__":
    main()

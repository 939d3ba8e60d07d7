"""Draw the README's tracking figure: the thesis's 3.3.4 roll step and the JSBSim global5000 roll pulse.

Run from the repository root: ``python docs/make_figures.py`` (about 15 s); it writes
``docs/figures/tracking.png`` (README), ``memory.png`` (the method page) and ``identification.png`` (the any-aircraft page).
The fleet figure is ``fleet.png`` of ``flightmfsmc fleet``, copied.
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


def memory(out=ROOT / "docs" / "figures" / "memory.png"):
    """The 3.3.4 roll step with the four readings of the memory term (the printed one diverges)."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for name in ("command2", "command1", "actuator2", "actuator1"):
        out_run = run_scenario(ROOT / f"scenarios/thesis/ablation/3_3_4_roll_{name}.toml", ["run.t_final_s=2.0"])
        log, s = out_run.log, out_run.summary
        label = name + (f" (stopped at {s['t_stop_s']:.3f} s)" if s["status"] != "ok" else "")
        ax.plot(log["t_s"], log["p_radps"], lw=1.0, label=label)
    ax.plot(log["t_s"], log["p_radps_ref"], "k--", lw=1.0, label="desired")
    ax.set_ylim(-5, 30)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("p [rad/s]")
    ax.set_title("3.3.4 roll step: the four readings of the memory term", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    print("wrote", out)


def identification(out=ROOT / "docs" / "figures" / "identification.png"):
    """Zero tuning on the thesis model: the excitation, and the identified effectiveness against the model's."""
    log = run_scenario(ROOT / "scenarios/thesis/ablation/3_3_4_roll_zero_tuning.toml", ["run.t_final_s=2.0"]).log
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.6))
    on = log["t_s"][log["zt_excitation_flag"] > 0.5]
    for ax in axes:
        ax.axvspan(0.0, float(on.iloc[-1]), color="tab:olive", alpha=0.15, lw=0, label="excitation")
        ax.grid(alpha=0.3)
    early = log["t_s"] < 1.0      # before the roll step at 1 s: the excitation and the quiet engaged law
    for c, name in (("da_rad", "aileron"), ("dr_rad", "rudder")):
        axes[0].plot(log["t_s"][early], log[c][early], lw=1.0, label=f"{name} position")
    axes[0].set_ylabel("surface [rad]")
    axes[0].set_xlabel("t [s] (before the step command at 1 s)")
    axes[0].legend(fontsize=7)
    for name, col in (("aileron", "tab:blue"), ("rudder", "tab:orange")):
        bh = next(c for c in log.columns if c.startswith(f"{name}_b_hat_"))
        bt = next(c for c in log.columns if c.startswith(f"{name}_b_true_"))
        axes[1].plot(log["t_s"], log[bh] / log[bt], color=col, lw=1.0, label=f"{name}: identified / model")
    axes[1].axhline(1.0, color="k", lw=0.6)
    axes[1].set_ylim(0.9, 1.1)
    axes[1].set_ylabel("b_hat / b [-]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=7)
    fig.suptitle("Zero tuning: 0.5 s of doublets, then the law engages on the identified effectiveness", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    print("wrote", out)


if __name__ == "__main__":
    main()
    memory()
    identification()

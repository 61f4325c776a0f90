"""Report sections over time, ball at 3 m/s: contact force and torque from the launch, and the ablation after the ball left."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gyf.evaluation import plots
from gyf.evaluation.report.cells import ReproduceCfg, cell_dir, reduced, summary
from gyf.evaluation.report.markdown import MODES_HEAD, md_table, modes, stat, write_csv
from gyf.evaluation.report.paper import ABLATION_WINDOW_S, BALL3, METHODS
from gyf.evaluation.report.stats import clearly_lower
from gyf.policy_store import read_torch_file, recorded_task
from gyf.robot.go1_model import PHYSICS_DT_S

Band = tuple[np.ndarray, np.ndarray]  # mean (T,), std (T,)


def _curves(
    cfg: ReproduceCfg,
    name: str,
    t_s: np.ndarray,
    contact: dict[str, Band],
    torque: dict[str, Band],
    title: str,
    xlabel: str,
) -> None:
    """``name``.csv and ``name``.png (two panels) from controller -> contact and torque bands."""
    header = ["t_s"]
    for c in contact:
        header += [f"{c}_contact_n_mean", f"{c}_contact_n_std", f"{c}_torque_nm_mean", f"{c}_torque_nm_std"]
    cols = [v for c in contact for v in (*contact[c], *torque[c])]  # in the header's order
    rows = [[f"{ti:.3f}"] + [f"{v[i]:.3f}" for v in cols] for i, ti in enumerate(t_s)]
    write_csv(cfg.out / f"{name}.csv", header, rows)
    panels = {
        "non-foot contact force [N]": {METHODS[c][0]: band for c, band in contact.items()},
        "joint torque magnitude |τ| [N·m]": {METHODS[c][0]: band for c, band in torque.items()},
    }
    plots.band_figure(t_s, panels, cfg.out / f"{name}.png", title, xlabel)


def contact_torque(cfg: ReproduceCfg, methods: tuple[str, ...]) -> str:
    contact, torque, rows = {}, {}, []
    for c in methods:
        r, label = reduced(cell_dir(cfg.out, c, BALL3)), METHODS[c][0]
        contact[c] = r["launch_contact_mean"], r["launch_contact_std"]
        torque[c] = r["launch_torque_mean"], r["launch_torque_std"]
        summ = summary(cfg, c, BALL3)
        peak = stat(summ["peak_contact_force_n"])
        rows.append(
            [label, peak, f"{np.nanmax(contact[c][0]):.0f}", f"{float(r['launch_torque_avg']):.1f}", modes(summ)]
        )
    t = np.arange(len(next(iter(contact.values()))[0])) * PHYSICS_DT_S
    _curves(
        cfg,
        "contact_torque_ball3",
        t,
        contact,
        torque,
        f"ball at 3 m/s, mean ± std of {cfg.rollouts} rollouts",
        "time since the ball's launch [s]",
    )
    md = [
        "## Contact force and torque over time, ball at 3 m/s",
        "",
        "![contact force and torque](contact_torque_ball3.png)",
        "",
        "Scenario `ball3`: standing 1 s (the working policy), then the 10 kg ball at 3 m/s from a random direction; "
        "curves at physics rate (200 Hz) from the launch, mean ± std over the stable rollouts. The torque magnitude "
        "is the 2-norm over the 12 joints.",
        "",
        *md_table(
            [
                "method",
                "peak contact force [N] (per rollout)",
                "peak of the mean curve [N]",
                "mean torque magnitude [N·m]",
                MODES_HEAD,
            ],
            rows,
        ),
        "",
        "The paper (Fig. 'Comparison based on contact forces and torques') gives no numbers: GYF's contact force "
        "mean and variance well below both baselines, Damping's torque below GYF's, the Standing policy's torque "
        "high early on. CSV: `contact_torque_ball3.csv`.",
    ]
    return "\n".join(md) + "\n"


def trained_on(policy: Path) -> str:
    """What the report says of a policy file's training starts: the scenario of its last run, as recorded."""
    scenario = recorded_task(read_torch_file(policy, "policy")).get("scenario")
    if scenario is None:
        return "its policy file records no training scenario"
    return f"its policy file's last training run: `--task.scenario {scenario}`"


def ablation(cfg: ReproduceCfg, notes: list[str], policy: Path | None) -> tuple[str, list[str]]:
    """The ablation's section; returns markdown and, where GYF is not clearly below GYF w/o transition, that.

    ``policy`` is GYF w/o transition's transition controller (None when ``notes`` say it is missing)."""
    head = ["## Ablation: GYF w/o transition, ball at 3 m/s", ""]
    if policy is None:
        missing = "**Not run**: " + "; ".join(notes) + ". Nothing in this section is estimated or substituted."
        return "\n".join(head + [missing, ""]) + "\n", []
    length = int(round(ABLATION_WINDOW_S / PHYSICS_DT_S))
    contact, torque, rows, peaks, curve_peaks = {}, {}, [], {}, {}
    for c in ("gyf", "gyf-noball"):
        r, label = reduced(cell_dir(cfg.out, c, BALL3)), METHODS[c][0]
        contact[c] = r["after_contact_mean"], r["after_contact_std"]
        torque[c] = r["after_torque_mean"], r["after_torque_std"]
        peaks[c] = {
            "mean": float(r["after_peak_mean"]),
            "std": float(r["after_peak_std"]),
            "n": int(r["after_rollouts"]),
        }
        curve_peaks[c] = float(np.nanmax(contact[c][0]))
        peak = f"{peaks[c]['mean']:.0f} ± {peaks[c]['std']:.0f}"
        rows.append([label, peaks[c]["n"], peak, f"{curve_peaks[c]:.0f}"])
    change = peaks["gyf"]["mean"] / peaks["gyf-noball"]["mean"] - 1.0
    curve_change = curve_peaks["gyf"] / curve_peaks["gyf-noball"] - 1.0
    if clearly_lower(peaks["gyf"], peaks["gyf-noball"]):
        verdict, short = "lower, beyond 1.96 standard errors", []
    elif clearly_lower(peaks["gyf-noball"], peaks["gyf"]):
        verdict = "higher, beyond 1.96 standard errors"
        short = [
            f"ablation: GYF's peak contact force after the ball left is {change:+.0%} against GYF w/o transition's"
        ]
    else:
        verdict = "within 1.96 standard errors (n.s.)"
        short = [
            f"ablation: GYF's peak contact force after the ball left is not clearly below GYF w/o transition's ({change:+.0%}, n.s.)"
        ]
    _curves(
        cfg,
        "ablation_ball3",
        np.arange(length) * PHYSICS_DT_S,
        contact,
        torque,
        f"ball at 3 m/s, after the ball has left; mean ± std of {cfg.rollouts} rollouts",
        "time since the ball left the scene [s]",
    )
    md = head + [
        "![ablation](ablation_ball3.png)",
        "",
        "GYF w/o transition (`gyf-noball`) is the Guardian whose transition controller was trained without the "
        f"ball strikes near the stable modes ({trained_on(policy)}), everything else as GYF. As in the paper, the "
        "curves start when the ball leaves the scene (it is taken away once it no longer touches the robot, or "
        f"1 s after launch if it missed), so the strike itself is not in them; {ABLATION_WINDOW_S:.0f} s from there.",
        "",
        *md_table(
            ["method", "rollouts", "peak contact force after the ball left [N]", "peak of the mean curve [N]"], rows
        ),
        "",
        f"GYF's per-rollout peak is {change:+.0%} against GYF w/o transition's ({verdict}); the peak of its mean "
        f"curve {curve_change:+.0%}.",
        "",
        "The paper: GYF w/o transition's contact force has two distinct peaks, GYF's curve is relatively flat, "
        "and GYF does not use larger torques. CSV: `ablation_ball3.csv`.",
    ]
    return "\n".join(md) + "\n", short

"""Report section: Table II, the real-world release protocol in simulation."""

from __future__ import annotations

from gyf.evaluation.report.cells import ReproduceCfg, summary
from gyf.evaluation.report.markdown import MODES_HEAD, md_table, modes, stat, write_csv
from gyf.evaluation.report.paper import METHODS, METRICS_II, PAPER_TABLE_II
from gyf.tasks.starts import RELEASE_PITCHES_DEG


def table_ii(cfg: ReproduceCfg, methods: tuple[str, ...]) -> tuple[str, list[str]]:
    """Table II next to the paper's; returns markdown and where GYF is not the lowest (the paper's finding)."""
    head, csv_head = ["pitch", "method", "controller"], ["pitch_deg", "method", "controller"]
    for key, label in METRICS_II:
        head += [f"ours {label}", f"paper {label}"]
        csv_head += [f"{key}_mean", f"{key}_std", f"paper_{key}"]
    md_rows, csv_rows, short = [], [], []
    for a in RELEASE_PITCHES_DEG:
        means = {}
        for c in methods:
            s, (label, paper_row) = summary(cfg, c, f"release{a}"), METHODS[c]
            md, row = [f"{a}°", label, f"`{c}`"], [a, label, c]
            for (key, _), p in zip(METRICS_II, PAPER_TABLE_II[(a, paper_row)]):
                md += [stat(s[key]), f"{p:.1f}"]
                row += [s[key]["mean"], s[key]["std"], p]
            means[c] = [s[key]["mean"] for key, _ in METRICS_II]
            md_rows.append(md + [modes(s)])
            csv_rows.append(row)
        for i, (_, mlabel) in enumerate(METRICS_II):
            g = means["gyf"][i]
            lower = [METHODS[c][0] for c in methods[1:] if None not in (g, means[c][i]) and means[c][i] <= g]
            if lower:
                short.append(f"release at {a}°, {mlabel}: GYF is not the lowest ({', '.join(lower)} at or below it)")
    write_csv(cfg.out / "table_ii.csv", csv_head, csv_rows)
    md = [
        "## Table II: the real-world release protocol, in simulation",
        "",
        "The paper locks the robot's joints in the standing pose, holds it pitched nose-up from the regular mode, "
        "starts the controller and lets go. Here (scenarios `release45` … `release135`): the standing joint pose, "
        "pitched nose-up by the angle (90° is the standing mode's pitch; beyond it the robot leans backwards), at "
        "rest with its lowest point 1 mm above the ground. The joints are held by PD to the standing pose (Kp 20) "
        "until the controller's first command arrives after the 20 ms action delay; from the first step on the "
        f"controller under test drives. Peaks over the 3 s from the release, mean ± std over {cfg.rollouts} rollouts "
        "(domain randomization and observation noise on). The paper's numbers are the real robot's (GYF: mean of 3 "
        "runs, baselines: 1 run each; its IMU saturates, so the baselines' true peaks may be higher).",
        "",
        *md_table(head + [MODES_HEAD], md_rows),
        "",
        "CSV: `table_ii.csv`.",
    ]
    return "\n".join(md) + "\n", short

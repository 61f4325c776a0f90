"""Markdown table of several evaluation summaries, next to the paper's Table I where it has a value."""

from __future__ import annotations

# Paper, Table I (5000 rollouts each): (scenario, method) -> (contact N, jerk m/s³, net force N) as (mean, std).
PAPER_TABLE_I = {
    ("stage", "gyf"): ((927.53, 1120.41), (3326.09, 1909.23), (328.84, 187.39)),
    ("ball", "gyf"): ((768.83, 971.40), (3045.31, 1859.27), (287.79, 190.91)),
    ("drop", "gyf"): ((32.96, 72.82), (1031.60, 289.94), (100.36, 26.64)),
    ("stage", "standing"): ((1826.52, 1243.09), (4661.36, 1976.24), (435.66, 196.06)),
    ("ball", "standing"): ((1898.42, 1216.88), (4710.29, 1805.00), (439.44, 168.42)),
    ("drop", "standing"): ((1614.06, 887.46), (3859.92, 1130.01), (340.11, 104.52)),
    ("stage", "damping"): ((1485.66, 1210.20), (4170.42, 1454.35), (399.55, 143.07)),
    ("ball", "damping"): ((1736.59, 1390.58), (3831.76, 1884.66), (359.36, 191.56)),
    ("drop", "damping"): ((1172.53, 1003.96), (3717.58, 1118.49), (358.98, 102.05)),
}
# Paper, Table II (real robot, released at a pitch from the regular mode; GYF 3 runs, baselines 1):
# (pitch deg, method) -> (peak base acc m/s², peak base jerk m/s³). The paper notes the IMU saturates,
# so the baselines' true peaks may be higher.
PAPER_TABLE_II = {
    (45, "gyf"): (20.2, 1203.08), (75, "gyf"): (25.71, 1424.37),
    (105, "gyf"): (26.85, 1423.46), (135, "gyf"): (17.23, 1177.45),
    (45, "standing"): (29.58, 1734.56), (75, "standing"): (34.78, 1934.76),
    (105, "standing"): (46.22, 2567.05), (135, "standing"): (32.34, 1569.56),
    (45, "damping"): (40.53, 2323.48), (75, "damping"): (42.30, 2543.44),
    (105, "damping"): (44.23, 2329.88), (135, "damping"): (29.27, 1667.79),
}
_KEYS = ("peak_contact_force_n", "peak_base_jerk_m_s3", "peak_base_net_force_n")
# Our controller whose paper row is compared: on `drop` the paper's GYF runs its transition
# controller from the first step (the planner selects it at once), so ours is compared with it.
PAPER_ROW = {"damping": "damping", "standing": "standing", "gyf": "gyf", "transition": "gyf"}


def _cell(stat: dict) -> str:
    return "-" if stat["mean"] is None else f"{stat['mean']:.0f} ± {stat['std']:.0f}"


def suite_table(summaries: list[dict]) -> str:
    lines = [
        "| scenario | controller | rollouts | peak contact force [N] | peak base jerk [m/s³] | peak base net force [N] "
        "| peak base acc [m/s²] | final mode reg / rev / stand / none | unstable | paper (contact / jerk / net) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        f = s["final_mode_fraction"]
        modes = " / ".join(f"{100 * f[k]:.0f}%" for k in ("regular", "reversed", "standing", "none"))
        paper = PAPER_TABLE_I.get((s["scenario"], PAPER_ROW.get(s["controller"], "")))
        paper_txt = " / ".join(f"{m:.0f} ± {sd:.0f}" for m, sd in paper) if paper else "-"
        lines.append(
            f"| {s['scenario']} | {s['controller']} | {s['rollouts']} | "
            + " | ".join(_cell(s[k]) for k in _KEYS)
            + f" | {_cell(s['peak_base_acc_m_s2'])} | {modes} | {s['unstable_resets']} | {paper_txt} |"
        )
    return "\n".join(lines) + "\n"


def reduction_table(summaries: list[dict], baseline: str = "damping") -> str:
    """Per scenario, how much lower each controller's means are than the baseline's, next to the paper's."""
    base = {s["scenario"]: s for s in summaries if s["controller"] == baseline}
    lines = [
        f"| scenario | controller | contact force vs {baseline} | jerk vs {baseline} | net force vs {baseline} | paper GYF vs Damping |",
        "|---|---|---|---|---|---|",
    ]
    for s in summaries:
        b = base.get(s["scenario"])
        if s["controller"] == baseline or b is None:
            continue
        ours = []
        for k in _KEYS:
            m, mb = s[k]["mean"], b[k]["mean"]
            ours.append("-" if m is None or mb is None else f"{100 * (m - mb) / mb:+.0f} %")
        gyf, damp = PAPER_TABLE_I.get((s["scenario"], "gyf")), PAPER_TABLE_I.get((s["scenario"], "damping"))
        paper = " / ".join(f"{100 * (g[0] - d[0]) / d[0]:+.0f} %" for g, d in zip(gyf, damp)) if gyf and damp else "-"
        lines.append(f"| {s['scenario']} | {s['controller']} | " + " | ".join(ours) + f" | {paper} |")
    return "\n".join(lines) + "\n" if len(lines) > 2 else ""

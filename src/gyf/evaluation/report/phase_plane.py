"""Report section: the phase plane (g_z against the mean thigh angle) from fixed starts."""

from __future__ import annotations

import numpy as np

from gyf.evaluation import plots
from gyf.evaluation.report.cells import ReproduceCfg, cell_dir, reduced, summary
from gyf.evaluation.report.markdown import MODES_HEAD, md_table, modes, write_csv
from gyf.evaluation.report.paper import METHODS, PHASE_CONTROLLERS
from gyf.evaluation.report.stats import REGION_THIGH_HALF_WIDTH_RAD, phase_regions
from gyf.sim.batch_sim import CONTROL_DT_S
from gyf.tasks.starts import PHASE_STARTS


def phase_plane(cfg: ReproduceCfg) -> str:
    panels: dict[str, dict[str, np.ndarray]] = {}
    csv_rows, ends = [], []
    for c in PHASE_CONTROLLERS:
        label = METHODS[c][0]
        panels[label] = {}
        for start, (name, _) in PHASE_STARTS.items():
            r = reduced(cell_dir(cfg.out, c, name))
            curve = r["phase"]  # (T, 2)
            panels[label][start] = curve
            t = np.arange(len(curve)) * CONTROL_DT_S
            csv_rows += [[c, start, f"{ti:.2f}", f"{x:.4f}", f"{y:.4f}"] for ti, (x, y) in zip(t, curve)]
            (x0, y0), (x1, y1) = curve[0], curve[-1]
            final = modes(summary(cfg, c, name))
            visits = " / ".join(f"{100 * v:.0f}" for v in r["region_visits"])
            both = f"{100 * float(r['regular_and_reversed']):.1f} %"
            ends.append([label, start, f"{y0:+.2f}, {x0:.2f}", f"{y1:+.2f}, {x1:.2f}", f"{visits} %", both, final])
    write_csv(cfg.out / "phase_plane.csv", ["controller", "start", "t_s", "mean_thigh_rad", "gravity_z"], csv_rows)
    regions = phase_regions()
    plots.phase_plane_figure(
        panels,
        regions,
        cfg.out / "phase_plane.png",
        f"mean of {cfg.rollouts} rollouts per start, 3 s; red dot: start, triangle: end",
    )
    region_txt = "; ".join(
        f"{lab}: g_z {g[0]:+.1f}…{g[1]:+.1f}, thigh {q[0]:.2f}…{q[1]:.2f} rad" for lab, g, q in regions
    )
    md = [
        "## Phase plane: stable-mode transitions",
        "",
        "![phase plane](phase_plane.png)",
        "",
        "g_z is the z component of the unit gravity vector in the trunk frame (-1 regular, +1 reversed, 0 standing); "
        "the x axis is the mean of the four thigh joints. Each curve is the mean over the stable rollouts of "
        f"{cfg.rollouts} from one fixed start (domain randomization and observation noise make them differ), 3 s. "
        "Drop-like starts hold the regular joint pose 0.1 m above the ground; `standing` rests in the standing mode. "
        "Averaging mixes rollouts that end in different modes, so a curve can end between regions; the final-mode "
        "shares below say how they split.",
        "",
        "Shaded regions (the paper's A, B, C) are the mode classifier's g_z bands times the nominal pose's mean thigh "
        f"angle ± {REGION_THIGH_HALF_WIDTH_RAD} rad, drawn to read the plot, not computed basins: {region_txt}.",
        "",
        *md_table(
            [
                "method",
                "start",
                "start g_z, thigh",
                "end g_z, thigh",
                "entered A / B / C",
                "entered A and C",
                MODES_HEAD,
            ],
            ends,
        ),
        "",
        '"Entered": the share of the stable rollouts with at least one 50 Hz sample inside the region. The paper\'s '
        "figure shows GYF moving between regions and the Standing policy never reaching C (reversed). "
        "CSV: `phase_plane.csv`.",
    ]
    return "\n".join(md) + "\n"

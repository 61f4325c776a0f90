"""``gyf suite``: every listed controller on every listed scenario, a plan over the report's cells.

The cells are the report's (``report/cells.py``): cached under ``DIR/cells`` by their key, so a
rerun reads finished ones back. The table sets each summary next to the paper's Table I where it
has a value.
"""

from __future__ import annotations

from pathlib import Path

from gyf.evaluation.report.cells import Cell, ReproduceCfg, resolve_policies, run_cells, summary
from gyf.evaluation.report.markdown import stat
from gyf.evaluation.report.paper import METHODS, METRICS_I, PAPER_TABLE_I
from gyf.files import sha256_file
from gyf.tasks.scenarios import get_scenario

_KEYS = tuple(k for k, _ in METRICS_I)


def suite_table(summaries: list[dict]) -> str:
    lines = [
        "| scenario | controller | rollouts | peak contact force [N] | peak base jerk [m/s³] | peak base net force [N] "
        "| peak base acc [m/s²] | final mode reg / rev / stand / none | unstable | paper (contact / jerk / net) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        f = s["final_mode_fraction"]
        modes = " / ".join(f"{100 * f[k]:.0f}%" for k in ("regular", "reversed", "standing", "none"))
        paper = PAPER_TABLE_I.get((s["scenario"], METHODS.get(s["controller"], ("", None))[1]))
        paper_txt = " / ".join(f"{m:.0f} ± {sd:.0f}" for m, sd in paper) if paper else "-"
        lines.append(
            f"| {s['scenario']} | {s['controller']} | {s['rollouts']} | "
            + " | ".join(stat(s[k]) for k in _KEYS)
            + f" | {stat(s['peak_base_acc_m_s2'])} | {modes} | {s['unstable_resets']} | {paper_txt} |"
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


def suite(
    cfg: ReproduceCfg, controllers: tuple[str, ...], scenarios: tuple[str, ...], show_progress: bool = True
) -> Path:
    """Run (or read back) the cells (on ``cfg.model``'s robot where it names one), write ``DIR/results.md``
    and return its path."""
    files, _ = resolve_policies(cfg.policies)
    cells = [Cell(c, get_scenario(sc, cfg.model)) for sc in scenarios for c in controllers]
    run_cells(cells, cfg, files, {n: sha256_file(p) for n, p in files.items()}, show_progress)
    summaries = [summary(cfg, c.controller, c.scenario.name) for c in cells]
    out = cfg.out / "results.md"
    out.write_text(suite_table(summaries) + "\n" + reduction_table(summaries))
    return out

"""Report section: Table I under both protocols, GYF's reductions, and how much of the gap each protocol closes."""

from __future__ import annotations

from gyf.evaluation.report.cells import ReproduceCfg, summary
from gyf.evaluation.report.markdown import MODES_HEAD, md_table, metric, modes, pct, sample, stat, write_csv
from gyf.evaluation.report.paper import METHODS, METRICS_I, PAPER_SCENARIO, PAPER_TABLE_I, PROTOCOLS, TABLE_I_SCENARIOS
from gyf.evaluation.report.stats import clearly_lower, gap_closed, reduction_pct


def _reductions(cfg: ReproduceCfg, methods: tuple[str, ...], protocol: str) -> list[tuple]:
    """(scenario, baseline, metric index, ours %, paper %, clearly lower) for GYF against each baseline."""
    out = []
    for sc in TABLE_I_SCENARIOS:
        gyf = summary(cfg, "gyf", sc)
        for c in methods[1:]:
            base, paper_row = summary(cfg, c, sc), METHODS[c][1]
            paper_sc = PAPER_SCENARIO.get(sc, sc)
            for i, (key, _) in enumerate(METRICS_I):
                m, mb = metric(gyf, key, protocol)["mean"], metric(base, key, protocol)["mean"]
                ours = None if m is None or mb is None else reduction_pct(m, mb)
                paper = reduction_pct(
                    PAPER_TABLE_I[(paper_sc, "gyf")][i][0], PAPER_TABLE_I[(paper_sc, paper_row)][i][0]
                )
                clear = ours is not None and clearly_lower(sample(gyf, key, protocol), sample(base, key, protocol))
                out.append((sc, c, i, ours, paper, clear))
    return out


def _table_i_protocol(cfg: ReproduceCfg, methods: tuple[str, ...], protocol: str) -> tuple[list[str], list[str]]:
    """One protocol's Table I and reductions as markdown lines (CSV rows appended to the report's CSVs)."""
    head = ["scenario", "method", "controller", "rollouts"]
    for _, label in METRICS_I:
        head += [f"ours {label}", f"paper {label}"]
    md_rows = []
    for sc in TABLE_I_SCENARIOS:
        for c in methods:
            s, (label, paper_row) = summary(cfg, c, sc), METHODS[c]
            md = [sc, label, f"`{c}`", s["rollouts"]]
            for (key, _), (pm, psd) in zip(METRICS_I, PAPER_TABLE_I[(PAPER_SCENARIO.get(sc, sc), paper_row)]):
                md += [stat(metric(s, key, protocol)), f"{pm:.0f} ± {psd:.0f}"]
            md_rows.append(md + [modes(s), s["unstable_resets"]])
    red_head = ["scenario", "GYF vs"] + [f"{w} {label}" for _, label in METRICS_I for w in ("ours", "paper")]
    red_md: dict[tuple[str, str], list] = {}
    short = []
    by_pair: dict[tuple[str, str], dict[str, list[str]]] = {}
    for sc, c, i, ours, paper, clear in _reductions(cfg, methods, protocol):
        row = red_md.setdefault((sc, c), [sc, METHODS[c][0]])
        row += [pct(ours) + ("" if clear or ours is None or ours >= 0 else " (n.s.)"), pct(paper)]
        what = f"{METRICS_I[i][1].split(' [')[0]} {pct(ours)} (paper {pct(paper)})"
        kinds = by_pair.setdefault((sc, c), {"worse": [], "unclear": [], "weaker": []})
        if ours is not None and ours >= 0:
            kinds["worse"].append(what)
        elif ours is not None and not clear:
            kinds["unclear"].append(what)
        elif ours is not None and ours > paper / 2:
            kinds["weaker"].append(what)
    for (sc, c), kinds in by_pair.items():
        label, tag = METHODS[c][0], f"{protocol} protocol, {sc}"
        if kinds["worse"]:
            short.append(f"{tag}: GYF is not lower than {label} in " + ", ".join(kinds["worse"]))
        if kinds["unclear"]:
            short.append(
                f"{tag}: GYF is lower than {label}, but by less than 1.96 standard errors of the difference, in "
                + ", ".join(kinds["unclear"])
            )
        if kinds["weaker"]:
            short.append(
                f"{tag}: GYF's reduction against {label} is under half the paper's in " + ", ".join(kinds["weaker"])
            )
    md = [
        *md_table(head + [MODES_HEAD, "unstable"], md_rows),
        "",
        "GYF's change against each baseline (negative = GYF lower), ours and the paper's; (n.s.): lower by less "
        "than 1.96 standard errors of the difference of the means (unpaired, so conservative):",
        "",
        *md_table(red_head, list(red_md.values())),
    ]
    return md, short


def table_i(cfg: ReproduceCfg, methods: tuple[str, ...]) -> tuple[str, list[str]]:
    """Table I and GYF's reductions under both protocols, each next to the paper's, and how much of the gap
    to the paper's reductions its protocol closes; returns markdown and where we fall short."""
    csv_head = ["protocol", "scenario", "method", "controller", "rollouts"]
    for key, _ in METRICS_I:
        csv_head += [f"{key}_mean", f"{key}_std", f"paper_{key}_mean", f"paper_{key}_std"]
    csv_rows, red_rows, sections, short = [], [], [], []
    for protocol in PROTOCOLS:
        for sc in TABLE_I_SCENARIOS:
            for c in methods:
                s, (label, paper_row) = summary(cfg, c, sc), METHODS[c]
                row = [protocol, sc, label, c, s["rollouts"]]
                for (key, _), (pm, psd) in zip(METRICS_I, PAPER_TABLE_I[(PAPER_SCENARIO.get(sc, sc), paper_row)]):
                    m = metric(s, key, protocol)
                    row += [m["mean"], m["std"], pm, psd]
                csv_rows.append(row + [s["unstable_resets"]])
        red_rows += [
            [protocol, sc, METHODS[c][0], c, METRICS_I[i][0], ours, paper, clear]
            for sc, c, i, ours, paper, clear in _reductions(cfg, methods, protocol)
        ]
        md, sh = _table_i_protocol(cfg, methods, protocol)
        sections.append((protocol, md))
        short += sh
    write_csv(cfg.out / "table_i.csv", csv_head + ["unstable_resets"], csv_rows)
    write_csv(
        cfg.out / "table_i_reductions.csv",
        ["protocol", "scenario", "baseline", "controller", "metric", "ours_pct", "paper_pct", "clearly_lower"],
        red_rows,
    )
    phys = {(sc, c, i): (o, p) for sc, c, i, o, p, _ in _reductions(cfg, methods, "physics")}
    gap_md = []
    for sc, c, i, ours, paper, _ in _reductions(cfg, methods, "paper"):
        o_phys = phys[(sc, c, i)][0]
        closed = gap_closed(o_phys, ours, paper)
        gap_md.append(
            [
                sc,
                METHODS[c][0],
                METRICS_I[i][1].split(" [")[0],
                pct(paper),
                pct(o_phys),
                pct(ours),
                "-" if closed is None else f"{closed:.0f} %",
            ]
        )
    md = [
        "## Table I: simulation, GYF against the baselines",
        "",
        f"Peaks from the scenario's handover to the end, mean ± std over the stable rollouts of {cfg.rollouts} "
        "(paper: 5000), under two protocols (`docs/simulation.md`, 'Metrics'). **Physics protocol** (ours): maxima "
        "over the 5 ms physics steps of 3-D magnitudes, ground contacts only. **Paper protocol** (its official "
        "code's, facts sheet 8.2): one sample per 20 ms control step, vertical components only, every contact on "
        "the 13 non-foot bodies counted (the ball's too), the trunk's acceleration and jerk as 20 ms differences of "
        "its vertical velocity, net force 5.204 kg × |a_z|. Paper values are its Table I; every Damping row is "
        "compared with its Damping row, and `drop_code` (the official code's near-upright falls) with its `drop` row.",
        "",
    ]
    for protocol, lines in sections:
        md += [f"### {protocol.capitalize()} protocol", "", *lines, ""]
    md += [
        "### How much of the gap to the paper's reductions its protocol closes",
        "",
        "Per cell: the paper's reduction, ours under each protocol, and the share of the gap between our "
        "physics-protocol reduction and the paper's that measuring like the paper closes (100 %: the paper's "
        "reduction reached; negative: the gap widens).",
        "",
        *md_table(
            ["scenario", "GYF vs", "metric", "paper", "ours, physics", "ours, paper protocol", "gap closed"], gap_md
        ),
        "",
        "CSV: `table_i.csv`, `table_i_reductions.csv` (a `protocol` column each).",
    ]
    return "\n".join(md) + "\n", short

"""Markdown and CSV pieces shared by the report's sections."""

from __future__ import annotations

import csv
from pathlib import Path

MODES_HEAD = "final mode reg / rev / stand / none"


def stat(m: dict) -> str:
    """A {mean, std} as "mean ± std"."""
    return "-" if m["mean"] is None else f"{m['mean']:.0f} ± {m['std']:.0f}"


def modes(s: dict) -> str:
    f = s["final_mode_fraction"]
    return " / ".join(f"{100 * f[k]:.0f}%" for k in ("regular", "reversed", "standing", "none"))


def sample(s: dict, key: str, protocol: str = "physics") -> dict:
    """A cell's metric as {"mean", "std", "n"}, n its stable rollouts."""
    m = metric(s, key, protocol)
    return {"mean": m["mean"], "std": m["std"], "n": s["rollouts"] - s["unstable_resets"]}


def pct(v: float | None) -> str:
    return "-" if v is None else f"{v:+.0f} %"


def md_table(header: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    return lines + ["| " + " | ".join(map(str, r)) + " |" for r in rows]


def write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def metric(s: dict, key: str, protocol: str) -> dict:
    """A summary's {mean, std} of ``key`` under ``protocol`` ("physics" or "paper")."""
    return s[key] if protocol == "physics" else s["paper_protocol"][key]

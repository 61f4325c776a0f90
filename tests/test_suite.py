from gyf.evaluation.report.paper import PAPER_TABLE_I
from gyf.evaluation.suite import reduction_table, suite_table


def summary(controller, scenario, contact, jerk, net):
    stat = lambda m: {"mean": m, "std": 1.0}  # noqa: E731
    return {
        "controller": controller,
        "scenario": scenario,
        "rollouts": 10,
        "unstable_resets": 0,
        "peak_contact_force_n": stat(contact),
        "peak_base_jerk_m_s3": stat(jerk),
        "peak_base_net_force_n": stat(net),
        "peak_base_acc_m_s2": stat(net / 5.0),
        "final_mode_fraction": {"regular": 0.5, "reversed": 0.25, "standing": 0.0, "none": 0.25},
    }


def test_reduction_against_damping_and_the_papers():
    rows = [summary("damping", "drop", 1000.0, 4000.0, 400.0), summary("transition", "drop", 250.0, 3000.0, 500.0)]
    table = reduction_table(rows)
    # ours: -75 %, -25 %, +25 %; paper GYF vs Damping on drop: (32.96-1172.53)/1172.53 = -97 %, -72 %, -72 %
    assert "| drop | transition | -75 % | -25 % | +25 % | -97 % / -72 % / -72 % |" in table
    assert PAPER_TABLE_I[("drop", "gyf")][0] == (32.96, 72.82)


def test_suite_table_shows_the_papers_gyf_row_for_the_transition_controller():
    table = suite_table([summary("transition", "drop", 250.0, 3000.0, 500.0)])
    assert "33 ± 73 / 1032 ± 290 / 100 ± 27" in table
    assert "50% / 25% / 0% / 25%" in table


def test_suite_is_a_plan_over_cached_cells(tmp_path):
    from gyf.evaluation.report.cells import ReproduceCfg
    from gyf.evaluation.suite import suite

    cfg = ReproduceCfg(rollouts=4, seed=0, out=tmp_path, envs=4, threads=1)
    out = suite(cfg, ("damping", "hold-regular"), ("drop",), show_progress=False)
    text = out.read_text()
    assert "| drop | damping | 4 |" in text and "| drop | hold-regular | 4 |" in text
    cell = tmp_path / "cells" / "drop" / "damping" / "cell.json"
    stamp = cell.stat().st_mtime_ns
    suite(cfg, ("damping",), ("drop",), show_progress=False)
    assert cell.stat().st_mtime_ns == stamp  # read back, not rerun

"""What the report compares with: the paper's tables, and which of our methods stands for which of its rows."""

from __future__ import annotations

from gyf.tasks.scenarios import EVAL_SCENARIOS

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
    (45, "gyf"): (20.2, 1203.08),
    (75, "gyf"): (25.71, 1424.37),
    (105, "gyf"): (26.85, 1423.46),
    (135, "gyf"): (17.23, 1177.45),
    (45, "standing"): (29.58, 1734.56),
    (75, "standing"): (34.78, 1934.76),
    (105, "standing"): (46.22, 2567.05),
    (135, "standing"): (32.34, 1569.56),
    (45, "damping"): (40.53, 2323.48),
    (75, "damping"): (42.30, 2543.44),
    (105, "damping"): (44.23, 2329.88),
    (135, "damping"): (29.27, 1667.79),
}

METRICS_I = (
    ("peak_contact_force_n", "contact force [N]"),
    ("peak_base_jerk_m_s3", "jerk [m/s³]"),
    ("peak_base_net_force_n", "net force [N]"),
)
METRICS_II = (("peak_base_acc_m_s2", "peak acc [m/s²]"), ("peak_base_jerk_m_s3", "peak jerk [m/s³]"))
# Our controller -> (label in the report, the paper's row it is compared with).
METHODS = {
    "gyf": ("GYF", "gyf"),
    "standing": ("Standing", "standing"),
    "gyf-damping": ("Damping", "damping"),
    "damping": ("Damping from the handover", "damping"),
    "gyf-noball": ("GYF w/o transition", None),
    "gyf-damping-kd40": ("Damping, Kd 40 (code)", "damping"),
    # On `drop` the paper's GYF runs its transition controller from the first step (the planner
    # selects it at once), so the transition controller alone is compared with its GYF row.
    "transition": ("Transition controller", "gyf"),
}
TABLE_I_EXTRA = ("gyf-damping-kd40",)  # Table I rows only: the official code's Damping (Kp 0, Kd 40)
# Table I's scenarios; the official code's near-upright falls are compared with the paper's drop row.
TABLE_I_SCENARIOS = (*EVAL_SCENARIOS, "drop_code")
PAPER_SCENARIO = {"drop_code": "drop"}
PROTOCOLS = ("physics", "paper")
BALL3 = "ball3"
ABLATION_WINDOW_S = 2.0  # after the ball has left the scene
# The phase plane's starts (registered scenarios, so that any cell can be rerun with gyf eval)
# and the methods drawn.
PHASE_CONTROLLERS = ("gyf", "standing")

"""Safety metrics on small hand-computed cases."""

import numpy as np

from gyf.sim.physics import CODE_TRUNK_MASS_KG, ground_contact_force, jerk_magnitude, kinematic_acc, paper_contact_force
from gyf.tasks.safety import PaperProtocolPeaks, SafetyPeaks


def test_kinematic_acc_removes_the_accelerometer_gravity():
    at_rest = np.array([[[0.0, 0.0, 9.81]]])
    np.testing.assert_allclose(kinematic_acc(at_rest), 0.0, atol=1e-12)
    free_fall = np.zeros((1, 1, 3))
    np.testing.assert_allclose(kinematic_acc(free_fall)[0, 0], [0, 0, -9.81])


def test_jerk_is_backward_difference_over_dt():
    prev = np.array([[0.0, 0.0, 0.0]])
    acc = np.array([[[3.0, 4.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 0.0]]])
    jerk = jerk_magnitude(acc, prev, 0.005)
    np.testing.assert_allclose(jerk, [[5.0 / 0.005, 0.0, 5.0 / 0.005]])


def test_contact_force_sums_body_magnitudes():
    ground = np.zeros((1, 2, 3, 3))
    ground[0, 0, 0] = [3.0, 0.0, 4.0]  # |F| = 5 on one body
    ground[0, 0, 2] = [0.0, 0.0, -12.0]  # 12 on another
    f = ground_contact_force(ground)
    np.testing.assert_allclose(f, [[17.0, 0.0]])


def test_accumulator_peaks_and_net_force():
    acc = SafetyPeaks(num_envs=2, dt_s=0.01)
    a1 = np.array([[[0, 0, 1.0], [0, 0, 2.0]], [[0, 0, 0.0], [0, 0, 0.0]]])
    a2 = np.array([[[0, 0, 2.0], [0, 0, -6.0]], [[0, 0, 0.0], [0, 0, 1.0]]])
    contact = np.array([[1.0, 7.0], [0.0, 2.0]])
    acc.update(a1, contact)
    acc.update(a2, contact * 0.5)
    r = acc.result(np.array([5.0, 2.0]))
    # Env 0: accelerations 1, 2, 2, -6 -> jerks (the fresh first substep has none) 100, 0, 800.
    np.testing.assert_allclose(r["peak_base_jerk_m_s3"], [800.0, 100.0])
    np.testing.assert_allclose(r["peak_base_acc_m_s2"], [6.0, 1.0])
    np.testing.assert_allclose(r["peak_base_net_force_n"], [30.0, 2.0])
    np.testing.assert_allclose(r["peak_contact_force_n"], [7.0, 2.0])


def test_a_reset_environment_starts_its_peaks_and_jerk_afresh():
    acc = SafetyPeaks(num_envs=1, dt_s=0.01)
    acc.update(np.array([[[0, 0, 5.0], [0, 0, 5.0]]]), np.array([[40.0, 0.0]]))
    acc.reset(np.array([0]))
    acc.update(np.array([[[0, 0, -1.0], [0, 0, -1.0]]]), np.array([[3.0, 0.0]]))  # no jump from 5 to -1
    r = acc.result(np.ones(1))
    np.testing.assert_allclose(
        [r["peak_base_jerk_m_s3"][0], r["peak_base_acc_m_s2"][0], r["peak_contact_force_n"][0]], [0.0, 1.0, 3.0]
    )


def test_accumulator_names_the_body_that_bore_the_peak():
    """Two envs, 3 bodies, 2 substeps; the peak is the step's largest total, its body the largest share of it."""
    acc = SafetyPeaks(num_envs=2, dt_s=0.01)
    still = np.zeros((2, 2, 3))
    per_body = np.zeros((2, 2, 3))
    per_body[0, 1] = [1.0, 6.0, 2.0]  # env 0: total 9 on body 1
    acc.update(still, per_body.sum(-1), body_contact_n=per_body)
    later = np.zeros((2, 2, 3))
    later[0, 0] = [5.0, 0.0, 3.0]  # total 8 < 9: the peak stays body 1's
    later[1, 1] = [0.0, 0.0, 4.0]  # env 1's only contact, on body 2, but not counted (inactive)
    acc.update(still, later.sum(-1), active=np.array([True, False]), body_contact_n=later)
    np.testing.assert_array_equal(acc.peak_body, [1, -1])
    np.testing.assert_allclose(acc.peak_contact, [9.0, 0.0])


def test_paper_protocol_differences_the_trunk_velocity_at_20_ms():
    """v_z = 0, -0.2, -0.6, -0.6 m/s at 20 ms: a = -10, -20, 0 m/s², j (from the second step) = -500, +1000 m/s³."""
    peaks = PaperProtocolPeaks(np.array([0.0]), 0.02)
    for v in (-0.2, -0.6, -0.6):
        peaks.update(np.array([v]), np.zeros(1), np.ones(1, dtype=bool))
    r = peaks.result()
    np.testing.assert_allclose(r["peak_base_acc_m_s2"], [20.0])
    np.testing.assert_allclose(r["peak_base_jerk_m_s3"], [1000.0])
    np.testing.assert_allclose(r["peak_base_net_force_n"], [CODE_TRUNK_MASS_KG * 20.0])


def test_paper_protocol_counts_only_active_steps():
    peaks = PaperProtocolPeaks(np.zeros(2), 0.02)
    peaks.update(np.array([-1.0, -1.0]), np.array([300.0, 300.0]), np.array([True, False]))  # a = -50
    peaks.update(np.array([-1.0, -1.0]), np.array([10.0, 10.0]), np.array([True, True]))  # a = 0, j = 2500
    r = peaks.result()
    np.testing.assert_allclose(r["peak_base_acc_m_s2"], [50.0, 0.0])
    np.testing.assert_allclose(r["peak_base_jerk_m_s3"], [2500.0, 2500.0])
    np.testing.assert_allclose(r["peak_contact_force_n"], [300.0, 10.0])


def test_a_5_ms_spike_between_samples_is_missed_by_the_paper_protocol_and_caught_by_ours():
    """A 900 N vertical blow on one non-foot body during the second of four substeps, nothing at the last."""
    contact = np.zeros((1, 4, 5, 3))  # (n, S, nbody, 3)
    contact[0, 1, 2] = [0.0, 0.0, 900.0]
    contact[0, 3, 4] = [0.0, 0.0, 50.0]  # a foot: never counted
    non_foot, bodies = np.array([1, 2, 3]), np.array([1, 2, 3])
    np.testing.assert_allclose(paper_contact_force(contact, non_foot), [0.0])
    acc = SafetyPeaks(num_envs=1)
    ground = contact[:, :, bodies]  # the same blow as a ground contact
    acc.update(np.zeros((1, 4, 3)), ground_contact_force(ground))
    np.testing.assert_allclose(acc.peak_contact, [900.0])


def test_paper_contact_force_is_vertical_and_sums_every_non_foot_body():
    contact = np.zeros((1, 2, 4, 3))
    contact[0, -1, 1] = [300.0, 0.0, -40.0]  # its horizontal part is not counted
    contact[0, -1, 2] = [0.0, 0.0, 60.0]
    contact[0, -1, 3] = [0.0, 0.0, 1000.0]  # not a non-foot body here
    np.testing.assert_allclose(paper_contact_force(contact, np.array([1, 2])), [100.0])

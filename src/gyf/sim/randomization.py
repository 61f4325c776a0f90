"""Domain randomization, resampled per episode (paper: "Sim-to-real transfer").

The paper randomizes ground friction and restitution, Kp and Kd, base mass and
CoM position without publishing ranges; ours follow MuJoCo Playground's Go1
where it has one (friction, trunk mass, CoM) and are documented in
docs/simulation.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyf.errors import ConfigError
from gyf.robot import go1_constants as c
from gyf.sim.arrays import like
from gyf.sim.batch_sim import SimBase

NOMINAL_FRICTION = 1.0  # the ground's sliding friction with randomization off


@dataclass(frozen=True)
class RandomizationCfg:
    enabled: bool = True
    friction: tuple[float, float] = (0.4, 1.0)  # ground sliding friction
    restitution: tuple[float, float] = (0.0, 0.4)  # ground coefficient of restitution
    kp_scale: tuple[float, float] = (0.9, 1.1)
    kd_scale: tuple[float, float] = (0.9, 1.1)
    trunk_mass_delta_kg: tuple[float, float] = (-1.0, 1.0)
    trunk_com_shift_m: float = 0.03  # each axis uniform in +-this

    def __post_init__(self):
        for name in ("friction", "restitution", "kp_scale", "kd_scale", "trunk_mass_delta_kg"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ConfigError(
                    RandomizationCfg, name, f"must be a range (low, high) with low <= high, got {(lo, hi)}"
                )
        for name, (lo, hi) in (("friction", self.friction), ("kp_scale", self.kp_scale), ("kd_scale", self.kd_scale)):
            if lo <= 0:
                raise ConfigError(RandomizationCfg, name, f"must be positive, got {(lo, hi)}")
        if not (0.0 <= self.restitution[0] and self.restitution[1] <= 1.0):
            raise ConfigError(RandomizationCfg, "restitution", f"must lie in [0, 1], got {self.restitution}")
        if self.trunk_com_shift_m < 0:
            raise ConfigError(
                RandomizationCfg, "trunk_com_shift_m", f"must be non-negative, got {self.trunk_com_shift_m}"
            )


# MuJoCo's default contact (time constant 0.02 s, damping ratio 1) as stiffness and
# damping, so that restitution changes the damping alone and not the stiffness.
CONTACT_TIMECONST_S = 0.02
CONTACT_STIFFNESS = 1.0 / CONTACT_TIMECONST_S**2
CONTACT_CRITICAL_DAMPING = 2.0 / CONTACT_TIMECONST_S


def damping_ratio_for_restitution(e: np.ndarray) -> np.ndarray:
    """Contact damping ratio whose bounce has coefficient of restitution e.

    A damped spring contact rebounds with e = exp(-zeta pi / sqrt(1 - zeta^2)); inverted.
    """
    e = np.asarray(e, dtype=float)
    log_e = np.log(np.clip(e, 1e-12, 1.0))
    return np.where(e <= 0.0, 1.0, -log_e / np.sqrt(np.pi**2 + log_e**2))


def ground_solref(restitution: np.ndarray) -> np.ndarray:
    """(k, 2) MuJoCo solref in (-stiffness, -damping) form for ground restitution (k,)."""
    zeta = damping_ratio_for_restitution(restitution)
    return np.stack([np.full_like(zeta, -CONTACT_STIFFNESS), -CONTACT_CRITICAL_DAMPING * zeta], axis=1)


def apply_randomization(sim: SimBase, ids: np.ndarray, cfg: RandomizationCfg, rng: np.random.Generator) -> None:
    """Draw new physical parameters for simulations ``ids`` (host ints; nominal values when disabled).

    Draws come from the host ``rng`` whatever the simulation's namespace, so a device-resident run
    draws the CPU backend's parameters."""
    k = len(ids)
    g = sim.ground_geom_ids
    trunk = sim.trunk_id
    ref = sim.ref
    if not cfg.enabled:
        sim.geom_friction[np.ix_(ids, g, [0])] = NOMINAL_FRICTION
        sim.geom_solref[ids[:, None], g[None, :]] = like(ground_solref(np.zeros(k))[:, None], ref)
        sim.kp[ids] = c.KP_DEFAULT
        sim.kd[ids] = c.KD_DEFAULT
        sim.body_mass[ids, trunk] = sim.trunk_mass_kg
        sim.body_ipos[ids, trunk] = like(sim.trunk_com_b, ref)
        return
    friction = rng.uniform(*cfg.friction, size=(k, 1))
    sim.geom_friction[ids[:, None], g[None, :], 0] = like(friction, ref)
    sim.geom_solref[ids[:, None], g[None, :]] = like(ground_solref(rng.uniform(*cfg.restitution, size=k))[:, None], ref)
    sim.kp[ids] = like(c.KP_DEFAULT * rng.uniform(*cfg.kp_scale, size=(k, 1)), ref)
    sim.kd[ids] = like(c.KD_DEFAULT * rng.uniform(*cfg.kd_scale, size=(k, 1)), ref)
    sim.body_mass[ids, trunk] = like(sim.trunk_mass_kg + rng.uniform(*cfg.trunk_mass_delta_kg, size=k), ref)
    shift = rng.uniform(-cfg.trunk_com_shift_m, cfg.trunk_com_shift_m, size=(k, 3))
    sim.body_ipos[ids, trunk] = like(sim.trunk_com_b + shift, ref)


# What ``drawn_physics`` returns per simulation: each parameter's offset from its value with
# randomization off, scaled so the default ranges span about +-1.
DRAWN_PHYSICS = (
    "ground friction",
    "ground restitution (as 1 - contact damping ratio)",
    "Kp scale",
    "Kd scale",
    "trunk mass change",
    "trunk CoM shift x",
    "trunk CoM shift y",
    "trunk CoM shift z",
)
_DRAWN_PHYSICS_SCALE = (2.0, 1.5, 10.0, 10.0, 1.0, 1 / 0.03, 1 / 0.03, 1 / 0.03)


def drawn_physics(sim: SimBase) -> np.ndarray:
    """(n, 8) the physical parameters each simulation was drawn with (``DRAWN_PHYSICS``), for a
    critic that sees them. Read back from the model, so a disabled randomization reads zeros."""
    xp, ref = sim.xp, sim.ref
    g = int(sim.ground_geom_ids[0])  # floor and stage share every draw
    zeta = -sim.geom_solref[:, g, 1] / CONTACT_CRITICAL_DAMPING
    out = xp.stack(
        [
            sim.geom_friction[:, g, 0] - NOMINAL_FRICTION,
            1.0 - zeta,
            sim.kp[:, 0] / c.KP_DEFAULT - 1.0,
            sim.kd[:, 0] / c.KD_DEFAULT - 1.0,
            sim.body_mass[:, sim.trunk_id] - sim.trunk_mass_kg,
            *xp.unstack(sim.body_ipos[:, sim.trunk_id] - like(sim.trunk_com_b, ref), axis=1),
        ],
        axis=1,
    )
    return out * like(np.array(_DRAWN_PHYSICS_SCALE), ref)

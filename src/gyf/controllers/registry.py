"""Controllers by name, as the CLI knows them."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from gyf.controllers.base import Controller
from gyf.controllers.builtin import CODE_DAMPING_KD, DampingController, HoldController
from gyf.controllers.guardian import Guardian
from gyf.controllers.planner import load_planner
from gyf.controllers.policy import PolicyController
from gyf.policy_store import shipped_policy_path
from gyf.tasks.modes import Mode
from gyf.tasks.registry import SHIPPED_POLICIES

BUILTIN: dict[str, Callable[[int], Controller]] = {
    "damping": DampingController,
    "damping-kd40": lambda n: DampingController(n, kd=CODE_DAMPING_KD),
    "hold": lambda n: HoldController(n, Mode.STANDING),
    "hold-regular": lambda n: HoldController(n, Mode.REGULAR),
    "hold-reversed": lambda n: HoldController(n, Mode.REVERSED),
}
# Learned controllers: every policy a registered task ships (each file records its action space).
LEARNED = tuple(SHIPPED_POLICIES)


@dataclass(frozen=True)
class GuardianSpec:
    """The controllers in a Guardian's three slots, by name; the planner is always the planner file."""

    working: str
    transition: str = "transition"
    recovery: str = "recovery"


GUARDIANS = {
    "gyf": GuardianSpec("standing"),
    "gyf-hold": GuardianSpec("hold"),
    # The paper's Damping baseline: once the planner detects the fall, damping instead of the
    # transition controller, and damping throughout ("consistently operates in damping mode").
    "gyf-damping": GuardianSpec("standing", transition="damping", recovery="damping"),
    # The official code's Damping: Kp 0, Kd 40 once the fall is detected (facts sheet 8.3).
    "gyf-damping-kd40": GuardianSpec("standing", transition="damping-kd40", recovery="damping-kd40"),
    # The paper's ablation "GYF w/o transition": a transition controller trained without ball strikes.
    "gyf-noball": GuardianSpec("standing", transition="transition_noball"),
}
CONTROLLERS = (*BUILTIN, *LEARNED, *GUARDIANS)


def policies_used(name: str) -> tuple[str, ...]:
    """The policy files (by name: standing, transition, ..., planner) that controller ``name`` loads."""
    if name in LEARNED:
        return (name,)
    if name in GUARDIANS:
        spec = GUARDIANS[name]
        return ("planner", *(p for slot in (spec.working, spec.transition, spec.recovery) for p in policies_used(slot)))
    return ()


def make_controller(
    name: str, num_envs: int, checkpoint: Path | None = None, policies: Mapping[str, Path] | None = None
) -> Controller:
    """A controller by name; learned ones load ``checkpoint`` or the shipped policy.

    For a Guardian ``checkpoint`` is the planner file (default: the shipped planner); its
    low-level controllers are the shipped policies. ``policies`` replaces shipped files by
    policy name (``policies_used``), for this controller and the ones inside it.
    """
    files = dict(policies or {})
    if name in BUILTIN:
        if checkpoint is not None:
            raise ValueError(f"controller {name!r} takes no checkpoint")
        return BUILTIN[name](num_envs)
    if name in LEARNED:
        return PolicyController(name, num_envs, checkpoint or files.get(name) or shipped_policy_path(name))
    if name in GUARDIANS:
        spec = GUARDIANS[name]
        planner, _ = load_planner(checkpoint or files.get("planner") or shipped_policy_path("planner"))
        return Guardian(
            num_envs,
            planner.predict,
            working=make_controller(spec.working, num_envs, policies=files),
            transition=make_controller(spec.transition, num_envs, policies=files),
            recovery=make_controller(spec.recovery, num_envs, policies=files),
            name=name,
        )
    raise KeyError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")

"""Typed command configs from flags and config files: tyro for flags, a typed loader for TOML/JSON.

``--config FILE`` (TOML or JSON) sets a command's defaults and flags override the file; an
unknown key or a value of the wrong type is one ``UserError`` line.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
import sys
import tomllib
import typing
from pathlib import Path
from typing import Any

import tyro

from gyf.errors import ConfigError, UserError
from gyf.sim.batch_sim import SimCfg
from gyf.tasks.rl_task import TaskCfg


def load_config(cls: type, path: Path, base: Any = None) -> Any:
    """A ``cls`` instance with the defaults (or ``base``) overridden by a TOML or JSON file."""
    try:
        text = path.read_text()
    except OSError as e:
        raise UserError(f"cannot read config file {str(path)!r}: {e.strerror or e}") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise UserError(f"malformed config file {str(path)!r}: {e}") from None
    if not isinstance(data, dict):
        raise UserError(f"malformed config file {str(path)!r}: expected a table of keys")
    return apply_config(cls() if base is None else base, data, f"config file {str(path)!r}", "")


def apply_config(base: Any, data: dict, where: str, prefix: str) -> Any:
    """``base`` with the values of ``data`` (nested tables for nested configs), type-checked."""
    fields = {f.name for f in dataclasses.fields(base)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise UserError(
            f"{where}: unknown key(s) {', '.join(prefix + k for k in unknown)} (valid: {', '.join(sorted(fields))})"
        )
    values = {}
    for key, value in data.items():
        default = getattr(base, key)
        if dataclasses.is_dataclass(default):
            if not isinstance(value, dict):
                raise UserError(f"{where}: key {prefix + key!r} must be a table")
            values[key] = apply_config(default, value, where, f"{prefix}{key}.")
            continue
        if isinstance(default, Path) or (default is None and isinstance(value, str)):
            value = Path(value) if isinstance(value, str) else value
        elif isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        ok = default is None or (
            isinstance(default, bool) == isinstance(value, bool) and isinstance(value, type(default))
        )
        if not ok and isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if not ok:
            raise UserError(f"{where}: key {prefix + key!r} must be {type(default).__name__}, got {value!r}")
        values[key] = value
    return dataclasses.replace(base, **values)


def tyro_error_line(text: str) -> str:
    """The first message line of tyro's boxed error output."""
    for line in text.splitlines():
        line = re.sub(r"[\u2500-\u257f|]", "", line).strip()
        if re.fullmatch(r"[-+ ]*", line) or re.fullmatch(r"[-+ ]*[A-Z][a-z ]+[-+ ]*", line):
            continue  # box borders and the box title
        if line:
            return line
    return "invalid arguments"


def _field_path(t: Any, owner: type, field: str) -> tuple[str, ...] | None:
    """The attribute path to ``owner.field`` (or a subclass's) inside config type ``t``; None if it holds none."""
    if isinstance(t, type) and issubclass(t, owner):
        return (field,)
    if not dataclasses.is_dataclass(t):
        return None
    hints = typing.get_type_hints(t)
    for f in dataclasses.fields(t):
        found = _field_path(hints.get(f.name), owner, field)
        if found:
            return (f.name, *found)
    return None


def flag_for(cls: type, owner: type, field: str) -> str:
    """The flag that sets ``owner.field`` inside config ``cls`` (``--env.sim.action-delay-s``)."""
    return _flag(_field_path(cls, owner, field) or (field,))


def _flag(path: tuple[str, ...]) -> str:
    return "--" + ".".join(path).replace("_", "-")


# Short flags for fields deep in a command's config tree, wherever the tree holds one of their owners:
# the simulation backend, and a training run's robot model (``gyf train NAME --model FILE``, the
# planner's data collection alike). An owner given as "module:Class" is looked up only once its
# module is loaded (a tree holding the class has loaded it): importing the planner's data module
# would load torch and the controllers at every command's start.
ALIASES: dict[str, tuple[tuple[type | str, str], ...]] = {
    "backend": ((SimCfg, "backend"),),
    "device": ((SimCfg, "device"),),
    "model": ((TaskCfg, "model_file"), ("gyf.training.planner_data:PlannerDataCfg", "model_file")),
}


def _owner(owner: type | str) -> type | None:
    if isinstance(owner, type):
        return owner
    module, name = owner.split(":")
    return getattr(sys.modules[module], name) if module in sys.modules else None


def expand_aliases(cls: type, argv: list[str]) -> list[str]:
    """``--backend X`` -> ``--env.sim.backend X`` (or ``--task.env.sim.backend X``), likewise ``--device``;
    ``--model F`` -> ``--task.model-file F`` (``--collect.model-file F``). A command whose own field has the alias's name keeps it."""
    out = []
    for a in argv:
        flag, eq, value = a.partition("=")
        owners = ALIASES.get(flag.removeprefix("--"), ()) if flag.startswith("--") else ()
        found = (_field_path(cls, t, name) for owner, name in owners if (t := _owner(owner)) is not None)
        path = next(filter(None, found), None)
        out.append(_flag(path) + eq + value if path else a)
    return out


def parse(name: str, cls: type, argv: list[str], default: Any = None) -> Any:
    """``cls`` from its defaults (or ``default``), ``--config FILE`` and the flags in ``argv``; a
    config that refuses a value (``ConfigError``) is one line naming the flag."""
    try:
        return _parse(name, cls, expand_aliases(cls, argv), default)
    except ConfigError as e:
        raise UserError(f"{flag_for(cls, e.owner, e.field)} {e.message}") from None


def _parse(name: str, cls: type, argv: list[str], default: Any = None) -> Any:
    default = cls() if default is None else default
    if "--config" in argv:
        i = argv.index("--config")
        if i + 1 >= len(argv):
            raise UserError("--config needs a file path")
        default = load_config(cls, Path(argv[i + 1]), default)
        argv = argv[:i] + argv[i + 2 :]
    if "-h" in argv or "--help" in argv:
        return tyro.cli(cls, args=argv, default=default, prog=f"gyf {name}")
    buf = io.StringIO()
    try:
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
            return tyro.cli(cls, args=argv, default=default, prog=f"gyf {name}")
    except SystemExit as e:
        if e.code:
            raise UserError(tyro_error_line(buf.getvalue())) from None
        raise

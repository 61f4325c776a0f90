"""The package's layers point one way: a module imports only from its own layer or below."""

import ast
from pathlib import Path

import gyf

# Bottom to top. Top-level modules (errors, policy_store) are the lowest layer; cli sits on top.
LAYERS = ("", "robot", "sim", "tasks", "controllers", "training", "evaluation", "runtime", "cli")
SRC = Path(gyf.__file__).parent


def _layer(module: str) -> int:
    """gyf.sim.batch_sim -> index of "sim"; gyf.errors -> 0; gyf.cli -> the top."""
    parts = module.split(".")
    if len(parts) == 2 and parts[1] != "cli":
        return 0
    return LAYERS.index(parts[1])


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
        elif isinstance(node, ast.Import):
            names += [a.name for a in node.names]
    return [n for n in names if n == "gyf" or n.startswith("gyf.")]


def _module(path: Path) -> str:
    return ".".join(("gyf", *path.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")


def test_no_module_imports_from_a_higher_layer():
    upward = []
    for path in sorted(SRC.rglob("*.py")):
        me = _module(path)
        for other in _imports(path):
            if other != "gyf" and _layer(other) > _layer(me):
                upward.append(f"{me} imports {other}")
    assert not upward, "\n".join(upward)


def test_every_package_is_a_known_layer():
    packages = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert packages <= set(LAYERS), packages - set(LAYERS)


def test_the_layer_rule_catches_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from gyf.evaluation.runner import run_rollouts\n")
    assert _layer(_imports(bad)[0]) > _layer("gyf.tasks.fall_env")

"""The package's import arrows point one way: read from every module's source (imports inside functions too).

Floors, bottom up: the policy (methods) · tasks (envs, then datasets) · evaluation · reports · benchmarks · commands.
Methods and tasks never import each other; evaluation composes them. `hub.py` (pushing) and the package's
`__init__` (which registers the env types with LeRobot) sit above the policy and are not checked here.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parents[1] / "lerobot_latentfb"
METHODS = {"equations", "heads", "backbones", "configuration_latentfb", "modeling_latentfb", "processor_latentfb",
           "training", "model_card", "frames", "errors", "provenance"}  # fmt: skip
ABOVE_EVALUATION = {"reports", "benchmarks", "scripts", "hub"}


def area(module: str) -> str:
    """`lerobot_latentfb.evaluation.noise` → `evaluation`; a top-level module → its own name."""
    return module.split(".")[1] if module.count(".") else module


def imports_of(path: Path) -> set[str]:
    """Every lerobot_latentfb module `path` imports, as dotted names (`from pkg import mod` counts as pkg.mod)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in found if m.startswith("lerobot_latentfb.") and is_module(m)}


def is_module(dotted: str) -> bool:
    """A module or package of ours (not a name imported from one)."""
    path = PACKAGE.parent / dotted.replace(".", "/")
    return path.with_suffix(".py").is_file() or path.is_dir()


def modules() -> list[tuple[str, set[str]]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        out.append((name, {area(m) for m in imports_of(path) if m != name}))
    return out


# What each area may not import.
FORBIDDEN = {
    **{m: {"envs", "datasets", "evaluation", *ABOVE_EVALUATION} for m in METHODS},
    "envs": {"datasets", "evaluation", *ABOVE_EVALUATION, *(METHODS - {"errors"})},
    "datasets": {"evaluation", *ABOVE_EVALUATION, *(METHODS - {"errors", "frames"})},
    "evaluation": ABOVE_EVALUATION,
    "reports": {"benchmarks", "scripts", "hub"},
    "benchmarks": {"scripts"},
}


@pytest.mark.parametrize("name,imported", modules(), ids=[m for m, _ in modules()])
def test_imports_point_down(name, imported):
    forbidden = FORBIDDEN.get(area(name), set())
    assert not imported & forbidden, f"{name} imports {sorted(imported & forbidden)}"


def test_commands_share_only_the_command_plumbing():
    for name, _ in modules():
        if area(name) != "scripts":
            continue
        path = PACKAGE.parent / (name.replace(".", "/") + ".py")
        others = {m for m in imports_of(path) if m.startswith("lerobot_latentfb.scripts.")}
        assert others <= {"lerobot_latentfb.scripts.cli", "lerobot_latentfb.scripts.analysis_args"}, name


def test_no_import_cycle_between_policy_and_hub():
    policy = PACKAGE / "modeling_latentfb.py"
    assert "lerobot_latentfb.hub" not in imports_of(policy)


def test_envs_import_no_dataset_module():
    """At run time too: importing the env types (what LeRobot's plugin discovery does) loads no dataset module."""
    code = "import sys, lerobot_latentfb.envs; print([m for m in sys.modules if 'latentfb.datasets' in m])"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and result.stdout.strip() == "[]", result.stdout + result.stderr[-2000:]

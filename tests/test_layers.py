"""The layers of docs/architecture.md: data flows down, no module imports one above it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Module prefix -> layer (lower layers never import higher ones).
LAYERS = {
    "controllers": 0,
    "vsenvs.camera": 1,
    "vsenvs.sampling": 1,
    "vsenvs.streams": 1,
    "vsenvs.contexts": 1,
    "vsenvs.profiling": 1,
    "vsenvs.sim": 2,
    "vsenvs.robots": 3,
    "vsenvs.sensors": 3,
    "vsenvs.envs": 4,
    "vsenvs": 5,  # the package, its registry, wrappers, goal variants, agents, dm_env
    "benchmarks": 6,
}


def layer(module: str) -> int | None:
    """The layer of ``module`` (its longest matching prefix), None outside the project."""
    for prefix in sorted(LAYERS, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return LAYERS[prefix]
    return None


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


_MODULES = [
    p for package in ("controllers", "vsenvs", "benchmarks") for p in (ROOT / package).rglob("*.py")
]


@pytest.mark.parametrize("path", _MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_layer_above_its_own(path):
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
    own = layer(module)
    above = sorted(name for name in _imports(path) if (layer(name) or -1) > own)
    assert not above, f"{module} (layer {own}) imports {above}"


def test_the_camera_model_lies_below_the_simulator():
    assert layer("vsenvs.camera") < layer("vsenvs.sim") < layer("vsenvs.sensors.devices")
    assert "vsenvs.sensors" not in " ".join(_imports(ROOT / "vsenvs" / "sim.py"))

"""The packages' layers, read from the source: every import points downwards, and the cores
never import rclpy.

Layers, lowest first: ``msg_defs`` (the interface), ``ldog_common`` (model, math, plan data,
terrain), then the peers ``ldog_sim``, ``ldog_planner`` and ``ldog_control`` (none imports
another), then the tools' subpackages in the order recording/faults, analysis, bringup,
experiments. A package may import its own modules and anything of a lower layer.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS: dict[str, int] = {
    "msg_defs": 0,
    "ldog_common": 1,
    "ldog_sim": 2, "ldog_planner": 2, "ldog_control": 2,
    "ldog_tools.recording": 3, "ldog_tools.faults": 3,
    "ldog_tools.analysis": 4,
    "ldog_tools.bringup": 5,
    "ldog_tools.experiments": 6,
}
TOP = {name.split(".")[0] for name in LAYERS}
NODE_MODULES = {"node"}
"""Modules of the layer-2 packages that may import rclpy: the thin ROS nodes."""


def unit_of(module: str) -> str | None:
    """The layer unit (a key of LAYERS) a dotted module name belongs to, longest match first."""
    for name in sorted(LAYERS, key=len, reverse=True):
        if module == name or module.startswith(name + "."):
            return name
    return None


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute import in a file, also those inside functions."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            # "from pkg import module" imports the module
            out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return out


def sources() -> list[tuple[str, Path]]:
    files = []
    for top in sorted(TOP):
        for path in sorted((ROOT / top).rglob("*.py")):
            if "fallback" in path.parts:
                continue
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            files.append((module, path))
    return files


def violations() -> list[str]:
    bad = []
    for module, path in sources():
        mine = unit_of(module)
        if mine is None:  # ldog_tools/__init__.py: the package's docstring only
            continue
        for line, target in imports_of(path):
            theirs = unit_of(target)
            if theirs is None or theirs == mine:
                continue
            if LAYERS[theirs] >= LAYERS[mine]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {mine} (layer {LAYERS[mine]}) imports {target} "
                           f"({theirs}, layer {LAYERS[theirs]})")
    return bad


def test_every_package_module_is_in_a_layer() -> None:
    loose = [m for m, _ in sources() if unit_of(m) is None and m != "ldog_tools"]
    assert loose == [], f"modules outside every layer: {loose}"


def test_imports_point_downwards_only() -> None:
    bad = violations()
    assert bad == [], "upward or sideways imports:\n" + "\n".join(bad)


@pytest.mark.parametrize("package", ["ldog_common", "ldog_sim", "ldog_planner", "ldog_control"])
def test_cores_never_import_rclpy(package: str) -> None:
    bad = []
    for module, path in sources():
        if unit_of(module) != package or module.rsplit(".", 1)[-1] in NODE_MODULES:
            continue
        bad += [f"{path.relative_to(ROOT)}:{line}: {target}" for line, target in imports_of(path)
                if target == "rclpy" or target.startswith("rclpy.")]
    assert bad == [], f"{package}'s core imports rclpy:\n" + "\n".join(bad)


def test_the_check_finds_an_upward_import(tmp_path: Path) -> None:
    """The reader sees an import inside a function, and the rule flags a core importing a tool."""
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from ldog_tools.analysis import report\n", encoding="utf-8")
    found = imports_of(src)
    assert (2, "ldog_tools.analysis.report") in found
    assert LAYERS[unit_of("ldog_tools.analysis.report")] > LAYERS[unit_of("ldog_sim.node")]
    assert unit_of("ldog_sim.safe_stop") == "ldog_sim"
    assert unit_of("ldog_common") == "ldog_common" and unit_of("ldog_commons.x") is None

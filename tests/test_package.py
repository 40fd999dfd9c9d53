"""Packaging contract: cheap import, version, configs shipped in the wheel."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pearl_fluid

ROOT = Path(__file__).resolve().parents[1]


def test_version_is_semver() -> None:
    parts = pearl_fluid.__version__.split(".")
    assert len(parts) == 3 and all(p.isdigit() for p in parts)


def test_import_does_not_start_taichi_or_torch() -> None:
    code = (
        "import sys, pearl_fluid\n"
        "bad = [m for m in ('taichi', 'torch') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_wheel_ships_the_hydra_configs(tmp_path: Path) -> None:
    """A non-editable install must find conf/: the wheel carries it as pearl_fluid/conf."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--quiet",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
    )
    (wheel,) = tmp_path.glob("pearl_fluid-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {n.split("pearl_fluid/conf/", 1)[1] for n in names if "pearl_fluid/conf/" in n}
    on_disk = {str(p.relative_to(ROOT / "conf")) for p in (ROOT / "conf").rglob("*.yaml")}
    assert on_disk, "conf/ holds no YAML"
    assert on_disk <= shipped, sorted(on_disk - shipped)
    modules = {str(p.relative_to(ROOT)) for p in (ROOT / "pearl_fluid").rglob("*.py")}
    missing = modules - set(names)
    assert not missing, f"modules left out of the wheel (add to pyproject packages): {missing}"


def _imports_of(path: Path) -> set[str]:
    """The ``pearl_fluid`` modules a source file imports (anywhere in the file)."""
    import ast

    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pearl"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("pearl"))
    return names


def test_train_modules_import_one_way() -> None:
    """Evaluation is its own layer: the two entry points use it and never each other."""
    train = Path(pearl_fluid.__file__).parent / "train"
    imports = {p.stem: _imports_of(p) for p in train.glob("*.py")}
    assert (
        not {"pearl_fluid.train.meta_train", "pearl_fluid.train.meta_test"} & imports["evaluation"]
    )
    assert "pearl_fluid.train.meta_test" not in imports["meta_train"]
    assert "pearl_fluid.train.meta_train" not in imports["meta_test"]
    for name in ("run", "rollout", "factories", "logging", "checkpoint", "plots"):
        assert not {"pearl_fluid.train.meta_train", "pearl_fluid.train.meta_test"} & imports[name]


def _layer_imports() -> dict[str, set[str]]:
    """Top-level layer (``sim``, ``envs``, ..., ``cli``) -> the layers and third-party
    packages its files import (relative imports resolved; a layer's own name left out)."""
    import ast

    root = Path(pearl_fluid.__file__).parent
    layers: dict[str, set[str]] = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root).with_suffix("").parts
        if parts == ("__init__",):
            continue
        layer = parts[0]
        found = layers.setdefault(layer, set())
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                package = parts[: len(parts) - node.level]  # the package the dots name
                name = ".".join(("pearl_fluid", *package, *(node.module or "").split(".")))
                modules = [name.rstrip(".")]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            elif isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            else:
                continue
            for module in modules:
                head = module.split(".")
                target = head[1] if head[0] == "pearl_fluid" and len(head) > 1 else head[0]
                found.add(target)
        found.discard(layer)
    return layers


#: The package layers each lower layer may import; ``config``, ``train``, ``cli`` and
#: ``commands`` sit above them all.
LOWER_LAYERS = {
    "sim": set(),
    "envs": {"sim"},
    "tasks": {"sim", "envs"},
    "nets": set(),
    "data": set(),
    "algos": {"nets", "data"},
}


def test_layers_import_one_way() -> None:
    """sim <- envs <- tasks, and nets / data <- algos, all below train <- cli; the learning
    half never imports the simulator's (docs/index.md, "Architecture", draws this graph)."""
    layers = _layer_imports()
    package = set(layers)
    for layer, allowed in LOWER_LAYERS.items():
        wrong = (layers[layer] & package) - allowed
        assert not wrong, f"{layer} imports {sorted(wrong)}; allowed {sorted(allowed)}"
    assert "torch" not in layers["sim"], "sim imports torch"
    for layer in ("nets", "data", "algos"):
        assert not {"taichi", "gymnasium"} & layers[layer], f"{layer} imports the simulator side"
    assert not {"cli", "commands"} & (layers["train"] | layers["config"])

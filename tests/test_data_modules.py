"""The data package's split (layout / locking / reader / repair / writer): public names only
across modules, every name that ``geopeg.data`` and ``geopeg.data.store`` exported before still
works, and no module over 400 lines."""

from __future__ import annotations

import ast
import importlib
import types
from pathlib import Path

import pytest

import geopeg
import geopeg.data

DATA_DIR = Path(geopeg.data.__file__).parent
# What geopeg.data exported before the split (its __all__ then), and store's public names;
# ``collect`` and ``repair`` are only the modules' names now (collect_dataset, repair_file).
PACKAGE_NAMES = [
    "ENV_NAME", "ENV_VERSION", "CollectConfig", "Demo", "DemoWriter", "actions_from_proprio",
    "collect_dataset", "delta_actions", "list_demos", "load_env_args",
    "load_env_config", "open_dataset", "read_demo", "repair_file", "repair_dataset", "dataset_info",
    "verify_dataset", "write_video",
]  # fmt: skip
STORE_NAMES = [
    "ENV_NAME", "ENV_VERSION", "ACTION_AHEAD", "MASK_DTYPE", "DEMO_RE", "actions_from_proprio",
    "delta_actions", "is_valid_index", "make_env_args", "Demo", "open_dataset", "demo_index",
    "scan", "read_env_args", "failed_seeds", "demo_seeds", "repair_file", "write_demo", "DemoWriter",
    "load_env_args", "load_env_config", "list_demos", "masked_demos", "read_demo",
]  # fmt: skip
SPLIT = ("layout", "locking", "reader", "repair", "writer")
OTHERS = ("merge", "seeds", "resume", "collect", "inspection", "store", "__init__")


def test_every_earlier_name_still_imports():
    for name in PACKAGE_NAMES:
        assert hasattr(geopeg.data, name), name
    assert set(PACKAGE_NAMES) <= set(geopeg.data.__all__)
    store = importlib.import_module("geopeg.data.store")
    for name in STORE_NAMES:
        assert hasattr(store, name), name


def test_no_package_attribute_hides_or_fakes_a_module():
    """Each name is one thing: a submodule's name is that module on its package (not a
    function of the same name), no module is made callable, and no module rewrites its class."""
    src = Path(geopeg.__file__).parent
    for init in src.rglob("__init__.py"):
        package = importlib.import_module(".".join(("geopeg", *init.parent.relative_to(src).parts)))
        for sub in init.parent.glob("*.py"):
            if sub.stem != "__init__" and hasattr(package, sub.stem):
                attr = getattr(package, sub.stem)
                assert isinstance(attr, types.ModuleType), (package.__name__, sub.stem)
                assert not callable(attr), (package.__name__, sub.stem)
    for path in src.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign | ast.AugAssign):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                assert not any(
                    isinstance(t, ast.Attribute) and t.attr == "__class__" for t in targets
                ), path
    assert geopeg.data.collect.collect_dataset is geopeg.data.collect_dataset
    assert geopeg.data.repair.repair_file is geopeg.data.repair_file


def test_store_reexports_the_split_modules_objects():
    store = importlib.import_module("geopeg.data.store")
    for mod_name in SPLIT:
        mod = importlib.import_module(f"geopeg.data.{mod_name}")
        for name in mod.__all__:
            assert getattr(store, name) is getattr(mod, name), (mod_name, name)
    assert len(store.__all__) == len(set(store.__all__))  # no name in two modules


def _private_imports(path: Path) -> list[str]:
    """``from geopeg... import _name`` statements of one file."""
    tree = ast.parse(path.read_text())
    return [
        f"{node.module}.{alias.name}"
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("geopeg")
        for alias in node.names
        if alias.name.startswith("_") and alias.name != "__all__"
    ]


@pytest.mark.parametrize("name", SPLIT + OTHERS)
def test_data_modules_use_only_public_names_and_stay_small(name):
    path = DATA_DIR / f"{name}.py"
    assert _private_imports(path) == []
    assert len(path.read_text().splitlines()) <= 400


# The order the READMEs state: layout <- locking <- reader <- repair <- writer <- resume <- merge;
# seeds imports no data module; collect and inspection come last.
CHAIN = (*SPLIT, "resume", "merge", "seeds", "collect", "inspection")


def test_data_modules_import_down_the_chain_only():
    """No data module imports one after it in CHAIN, and merge really needs resume."""
    for i, mod_name in enumerate(CHAIN):
        tree = ast.parse((DATA_DIR / f"{mod_name}.py").read_text())
        imported = {
            node.module.rsplit(".", 1)[-1]
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("geopeg.data.")
        }
        assert not imported & set(CHAIN[i:]), (mod_name, imported)
        if mod_name == "merge":
            assert "resume" in imported
        if mod_name == "seeds":
            assert imported == set()

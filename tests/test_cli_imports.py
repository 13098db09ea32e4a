"""The cli.py files only parse arguments, call the library and print: no library module (nor a
benchmark) imports one, and a test reaches into one only for what it defines itself (its
``main``, its argument classes), never for a library name it imports from elsewhere."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "geopeg"
# "geopeg.evaluate.cli.main" in a string (monkeypatch.setattr's target)
DOTTED = re.compile(r"\bgeopeg(?:\.[a-z_]+)?\.cli\.([A-Za-z_]\w*)")


def _module(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _cli_module(name: str) -> str | None:
    """The cli module that a dotted name is (or lies in): ``geopeg.cli``, ``geopeg.X.cli``."""
    parts = name.split(".")
    for i in (1, 2):
        if len(parts) > i and parts[0] == "geopeg" and parts[i] == "cli":
            return ".".join(parts[: i + 1])
    return None


def _imports(module: str, is_package: bool, tree: ast.AST) -> list[tuple[str, str, str]]:
    """``(cli module, name, bound as)`` for each import of or from a cli module in ``tree``
    (relative imports resolved against ``module``; name "" for the module itself)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if (cli := _cli_module(a.name)) and cli == a.name:
                    found.append((cli, "", a.asname or a.name))
            continue
        if not isinstance(node, ast.ImportFrom):
            continue
        base = node.module or ""
        if node.level:
            parts = module.split(".")
            up = ".".join(parts[: len(parts) - node.level + (1 if is_package else 0)])
            base = f"{up}.{base}" if base else up
        for a in node.names:
            if cli := _cli_module(base):
                found.append((cli, a.name, a.asname or a.name))
            elif cli := _cli_module(f"{base}.{a.name}"):
                found.append((cli, "", a.asname or a.name))
    return found


def _defined(cli: str) -> set[str]:
    """The top-level names a cli module defines itself (functions, classes, assignments)."""
    path = SRC.parent / (cli.replace(".", "/") + ".py")
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        targets = node.targets if isinstance(node, ast.Assign) else []
        targets += [node.target] if isinstance(node, ast.AnnAssign) else []
        names |= {t.id for t in targets if isinstance(t, ast.Name)}
    return names


def library_imports_of_cli(sources: dict[str, str]) -> list[str]:
    """``"M imports C"`` for each library module ``M`` (path relative to src/geopeg) that
    imports cli module ``C``; cli modules may import each other (the top one runs them)."""
    found = []
    for path, text in sources.items():
        if Path(path).name == "cli.py":
            continue
        module = _module(SRC / path)
        for cli, _, _ in _imports(module, Path(path).name == "__init__.py", ast.parse(text)):
            found.append(f"{module} imports {cli}")
    return found


def reaching_into(text: str) -> list[str]:
    """``"C.N"`` for each name ``N`` a test (or benchmark) takes from cli module ``C`` that
    ``C`` does not define itself: a library name that belongs in a library module."""
    tree = ast.parse(text)
    found, aliases = [], {}
    for cli, name, bound in _imports("tests.t", False, tree):
        if name:
            found += [f"{cli}.{name}"] if name not in _defined(cli) else []
        else:
            aliases[bound] = cli
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            cli = aliases.get(node.value.id)
            if cli and node.attr not in _defined(cli):
                found.append(f"{cli}.{node.attr}")
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            for m in DOTTED.finditer(node.value):
                cli = _cli_module(m.group(0))
                if cli and m.group(1) not in _defined(cli):
                    found.append(f"{cli}.{m.group(1)}")
    return found


def test_no_library_module_imports_a_cli_module():
    sources = {str(p.relative_to(SRC)): p.read_text() for p in SRC.rglob("*.py")}
    assert library_imports_of_cli(sources) == []


def test_tests_and_benchmarks_take_only_what_a_cli_module_defines():
    files = [*(ROOT / "tests").glob("*.py"), *(ROOT / "benchmarks").glob("*.py")]
    files = [f for f in files if f.name != Path(__file__).name]  # its examples below
    reached = {f.name: r for f in files if (r := reaching_into(f.read_text()))}
    assert reached == {}
    assert not [f.name for f in (ROOT / "benchmarks").glob("*.py")
                if _imports("benchmarks.b", False, ast.parse(f.read_text()))]  # fmt: skip


def test_the_walk_finds_each_way_of_importing_a_cli_module():
    """Not vacuous: absolute, relative, function-local and module imports of a cli module are
    found; a cli module importing another and a library import are not."""
    bad = {
        "pipeline/a.py": "from geopeg.evaluate.cli import main",
        "pipeline/b.py": "def f():\n    from ..report import cli",
        "probe/c.py": "from .cli import main",
        "report/__init__.py": "from .cli import main",
        "train/d.py": "import geopeg.cli",
        "report/ok.py": "from geopeg.report.results import results_report",
        "cli.py": "from geopeg.train.cli import parse",
    }
    assert sorted(library_imports_of_cli(bad)) == [
        "geopeg.pipeline.a imports geopeg.evaluate.cli",
        "geopeg.pipeline.b imports geopeg.report.cli",
        "geopeg.probe.c imports geopeg.probe.cli",
        "geopeg.report imports geopeg.report.cli",
        "geopeg.train.d imports geopeg.cli",
    ]
    text = (
        "from geopeg.evaluate.cli import main, run_eval\n"
        "from geopeg.evaluate import cli as ev\n"
        "ev.main([]); ev.EvalConfig()\n"
        "patch('geopeg.evaluate.cli._load_run_policy'); patch('geopeg.evaluate.cli.main')\n"
    )
    assert sorted(reaching_into(text)) == [
        "geopeg.evaluate.cli.EvalConfig",
        "geopeg.evaluate.cli._load_run_policy",
        "geopeg.evaluate.cli.run_eval",
    ]

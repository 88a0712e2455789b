"""The orchestrator's rooms: imports run one way (cli -> studies -> cosim -> stretcher_fmi),
and each room says in its docstring what lives there."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORCH = ROOT / "orchestrator"
RANK = {"files": 0, "cosim": 1, "studies": 2, "cli": 3}


def _imports(path: Path, module: str):
    """Absolute names of the orchestrator modules that `path` imports (anywhere in it)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                yield ".".join(base + ([node.module] if node.module else [])), node.lineno
            elif node.module:
                yield node.module, node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno


def _modules():
    for path in sorted(ORCH.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield path, ".".join(parts)


def test_imports_run_one_way():
    upward = []
    for path, module in _modules():
        room = module.split(".")[1] if "." in module else None
        for target, line in _imports(path, module):
            parts = target.split(".")
            if parts[0] == "orchestrator" and len(parts) > 1 and room in RANK \
                    and parts[1] in RANK and RANK[parts[1]] > RANK[room]:
                upward.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
            if parts[0] == "orchestrator" and module.startswith("stretcher_fmi"):
                upward.append(f"{path}:{line}")
    assert upward == []


def test_physics_never_imports_the_orchestrator():
    hits = [f"{p.relative_to(ROOT)}:{line}"
            for p in (ROOT / "src" / "stretcher_fmi").rglob("*.py")
            for target, line in _imports(p, "stretcher_fmi.x")
            if target.split(".")[0] == "orchestrator"]
    assert hits == []


def test_the_product_never_imports_the_test_support():
    """Fault injectors and other harness live under tests/support; no product module reaches
    them (the tests import the product, not the other way round)."""
    hits = [f"{p.relative_to(ROOT)}:{line} imports {target}"
            for p in list(ORCH.rglob("*.py")) + list((ROOT / "src").rglob("*.py"))
            + list((ROOT / "fmus").rglob("*.py"))
            for target, line in _imports(p, "x.y")
            if target.split(".")[0] in ("support", "tests", "conftest")]
    assert hits == []


def test_top_level_holds_only_the_rooms():
    top = sorted(p.name for p in ORCH.iterdir() if p.suffix == ".py" or (p / "__init__.py").exists())
    assert top == ["__init__.py", "cli", "cosim", "files.py", "studies"]
    for room in ("cosim", "studies", "cli"):
        doc = ast.get_docstring(ast.parse((ORCH / room / "__init__.py").read_text()))
        assert doc and "import" in doc, room

"""The tests' set-up has one home: benchmarks import it from tests/fixtures/, and no test imports bench/ (a
benchmark may change its numbers or its set-up at will without a test depending on it)."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return found


def test_no_test_imports_a_benchmark():
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in imported_modules(p) if m == "bench" or m.startswith("bench."))
                 for p in (ROOT / "tests").rglob("*.py")}
    assert {p: m for p, m in offenders.items() if m} == {}


def test_the_benchmarks_set_up_comes_from_the_fixtures():
    stack_users = [p.name for p in (ROOT / "bench").glob("*.py") if "tests.fixtures.stack" in imported_modules(p)]
    assert "load.py" in stack_users  # the loopback stack and simulated raters: tests/fixtures/stack.py
    assert not (ROOT / "bench" / "rater_load.py").exists()


def test_the_check_sees_an_import_of_bench(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import json\nfrom bench.load import main\n")
    assert "bench.load" in imported_modules(probe)

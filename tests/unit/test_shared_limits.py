"""Limits both ends state because the backend may not import the worker's task modules (pyproject.toml's
import contracts): read from the source, so neither Django nor Celery is loaded here."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def constant(path: str, name: str):
    tree = ast.parse((ROOT / path).read_text())
    values = [ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
              for target in node.targets if isinstance(target, ast.Name) and target.id == name]
    assert len(values) == 1, f"{path} defines {name} {len(values)} times"
    return values[0]


def test_the_demo_sample_cap_is_one_rule_at_both_ends_and_within_the_service():
    demo = constant("worker/demo_tasks.py", "MAX_SAMPLES")
    assert constant("backend/demo/api_views.py", "MAX_SAMPLES") == demo
    assert demo <= constant("worker/model_batches.py", "MAX_SAMPLES")


def test_the_decoding_methods_are_defined_once():
    assert constant("worker/tm2t/api.py", "METHODS") == ("beam", "greedy", "sample")
    assert "METHODS =" not in (ROOT / "worker/model_batches.py").read_text()

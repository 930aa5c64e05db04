"""The import contracts of pyproject.toml (run by `lint-imports` in `make test`) hold the boundaries: shown
here on a small tree with the project's package names that breaks each of them, and on one that keeps them."""
import os
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import worker

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def contracts() -> dict[str, dict]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    return {c["name"]: c for c in config["contracts"]}


def importlinter_section() -> str:
    """The [tool.importlinter] tables of the project's pyproject.toml, verbatim."""
    out, inside = [], False
    for line in (ROOT / "pyproject.toml").read_text().splitlines():
        if line.startswith("["):
            inside = line.lstrip("[").startswith("tool.importlinter")
        if inside:
            out.append(line)
    return "\n".join(out) + "\n"


# The motion core's two modules with dependencies of their own, as in the project (the contracts name them).
MOTION_CORE_EXTRAS = {"worker/motion/text.py": "import numpy as np\nimport spacy\n",
                      "worker/motion/synth/figure.py": "import numpy as np\nimport matplotlib\n"}
# Every external import of the motion core: NumPy and SciPy, and what the modules named here use besides.
MOTION_CORE_DEPENDENCIES = {"numpy", "scipy"}
MOTION_CORE_OWN_DEPENDENCIES = {"worker.motion.text": {"spacy"}, "worker.motion.synth.figure": {"matplotlib"},
                                "worker.motion.synth.corpus": {"tqdm"}}  # its progress bar, when asked for


def make_tree(root: Path, files: dict[str, str]) -> None:
    for package in ("backend", "backend/studies", "backend/raters", "backend/results", "backend/generation",
                    "backend/demo", "worker", "worker/motion", "worker/motion/synth", "worker/render", "worker/tm2t",
                    "worker/train"):
        (root / package).mkdir(parents=True, exist_ok=True)
        (root / package / "__init__.py").touch()
    files = {**MOTION_CORE_EXTRAS, **files}
    for m in pkgutil.iter_modules(worker.__path__):  # every module the contracts may name exists in the tree
        if m.ispkg:
            (root / "worker" / m.name).mkdir(exist_ok=True)
            (root / "worker" / m.name / "__init__.py").touch()
        else:
            (root / "worker" / f"{m.name}.py").touch()
    for name, text in files.items():
        (root / name).write_text(text)
    (root / "pyproject.toml").write_text(importlinter_section())


def lint(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([str(LINT_IMPORTS), "--config", str(root / "pyproject.toml"), "--no-cache"], check=False,
                          cwd=root, env=env, capture_output=True, text=True, timeout=120)


def verdicts(output: str) -> dict[str, str]:
    """{contract name: KEPT or BROKEN} from lint-imports' report (a verdict may add "(2 ignored imports)")."""
    names = contracts()
    return {name: word for line in output.splitlines() for name in names if line.startswith(name + " ")
            for word in [line[len(name) + 1:].split(" ", 1)[0]] if word in ("KEPT", "BROKEN")}


def test_the_backend_contract_names_every_part_of_the_worker_but_the_motion_core():
    parts = {f"worker.{m.name}" for m in pkgutil.iter_modules(worker.__path__)} - {"worker.motion"}
    backend = contracts()["Of the worker, the backend imports only the pure motion core (worker.motion)"]
    motion = contracts()["The motion core (worker.motion) is NumPy and SciPy"]
    shared = contracts()["The shared Celery settings (worker.celery_config) use the standard library only"]
    assert set(backend["forbidden_modules"]) == parts - {"worker.celery_config"}
    assert parts <= set(motion["forbidden_modules"])
    assert parts - {"worker.celery_config"} | {"worker.motion"} <= set(shared["forbidden_modules"])


def test_each_contract_fails_on_a_deliberate_violation(tmp_path):
    make_tree(tmp_path, {
        "backend/bad_torch.py": "import torch\n",
        "backend/bad_worker.py": "from worker.tm2t import api\n",
        "worker/bad_django.py": "from django.conf import settings\n",
        "worker/motion/bad_models.py": "import worker.tm2t\n",
        "backend/studies/bad_arrow.py": "from backend.raters import pool\n",
        "backend/studies/bad_panel.py": "from backend.generation import views\n",
        "backend/raters/bad_sibling.py": "from backend.generation import jobs\n",
        "backend/bad_text.py": "from worker.motion import text\n",
        "worker/motion/bad_plot.py": "import matplotlib\n",
        "worker/celery_config.py": "import celery\n",
    })
    result = lint(tmp_path)
    assert result.returncode == 1, result.stdout + result.stderr
    assert verdicts(result.stdout) == {name: "BROKEN" for name in contracts()}, result.stdout
    assert "backend.bad_torch -> torch" in result.stdout
    assert "backend.bad_worker -> worker.tm2t" in result.stdout
    assert "backend.studies.bad_arrow -> backend.raters" in result.stdout
    assert "backend.studies.bad_panel -> backend.generation" in result.stdout
    assert "backend.raters.bad_sibling -> backend.generation" in result.stdout
    assert "backend.bad_text -> worker.motion.text" in result.stdout
    assert "worker.motion.bad_plot -> matplotlib" in result.stdout


def test_a_backend_that_uses_only_the_motion_core_keeps_every_contract(tmp_path):
    make_tree(tmp_path, {
        "backend/uploads.py": "from django.conf import settings\nfrom worker.motion import io\n",
        "backend/raters/pool.py": "from backend.studies import models\n",
        "backend/results/loading.py": "from backend.raters import pool\nfrom backend.studies import models\n",
        "worker/motion/io.py": "import numpy as np\n",
        "worker/tm2t/api.py": "import torch\nfrom worker.motion import io\n",
        "worker/tasks.py": "from celery import shared_task\nfrom worker.tm2t import api\n",
    })
    result = lint(tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert verdicts(result.stdout) == {name: "KEPT" for name in contracts()}, result.stdout


def test_the_motion_core_imports_numpy_and_scipy_only_but_where_named():
    """The real dependencies of worker.motion, stated above and in pyproject.toml: a new one fails here."""
    import grimp

    graph = grimp.build_graph("worker", include_external_packages=True, cache_dir=None)
    found = {}
    for module in graph.find_descendants("worker.motion") | {"worker.motion"}:
        external = {m.split(".")[0] for m in graph.find_modules_directly_imported_by(module)
                    if not m.startswith("worker")} - set(sys.stdlib_module_names)
        extra = external - MOTION_CORE_DEPENDENCIES - MOTION_CORE_OWN_DEPENDENCIES.get(module, set())
        if extra:
            found[module] = sorted(extra)
    assert found == {}
    assert "spacy" in {m.split(".")[0] for m in graph.find_modules_directly_imported_by("worker.motion.text")}

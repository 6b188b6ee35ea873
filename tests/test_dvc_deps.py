"""dvc.yaml's deps are exactly what each stage's command imports, built here from the import graph.

A dep that a stage does not read re-runs the whole grid after an unrelated edit; a module it reads
but does not list leaves stale results cached. The graph follows every ``import`` statement of the
package's sources (including imports inside functions) and the agent classes that conf/agent/*.yaml
instantiate by name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _module_file(name: str) -> Path | None:
    path = SRC.joinpath(*name.split("."))
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return path.with_suffix(".py") if path.with_suffix(".py").is_file() else None


def _imported_names(path: Path, module: str) -> set[str]:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, *([node.module] if node.module else [])])
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)  # `from pkg import module`
    return names


def import_closure(roots: list[str]) -> set[Path]:
    """Every source file of shiftnorm that importing ``roots`` can execute (parent packages too)."""
    files: dict[str, Path] = {}
    todo = list(roots)
    while todo:
        parts = todo.pop().split(".")
        if parts[0] != "shiftnorm":
            continue
        for i in range(1, len(parts) + 1):
            name = ".".join(parts[:i])
            path = _module_file(name)
            if path is not None and name not in files:
                files[name] = path
                todo.extend(_imported_names(path, name))
    return set(files.values())


def agent_modules() -> list[str]:
    """The modules of the agent classes conf/agent names (a file that inherits one names none)."""
    models = [yaml.safe_load(p.read_text()).get("model", {}) for p in (ROOT / "conf/agent").glob("*.yaml")]
    return sorted({m["_target_"].rpartition(".")[0] for m in models if "_target_" in m})


def stage_sources(stage: str) -> set[Path]:
    """The .py files under the stage's src/ deps (a folder dep stands for every file in it)."""
    deps = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"][stage]["deps"]
    files = set()
    for dep in deps:
        path = ROOT / dep
        if dep.startswith("src/"):
            assert path.exists(), f"dvc.yaml stage {stage}: dep {dep} does not exist"
            files.update(path.rglob("*.py") if path.is_dir() else [path])
    return files


def _rel(files: set[Path]) -> list[str]:
    return sorted(str(p.relative_to(ROOT)) for p in files)


def test_train_stage_depends_on_exactly_what_training_imports() -> None:
    needed = import_closure(["shiftnorm.pipeline.cli", *agent_modules()])
    assert SRC / "shiftnorm/report/cli.py" not in needed  # training never imports the report
    assert _rel(stage_sources("train")) == _rel(needed)


def test_train_stage_depends_on_the_config_groups_it_composes() -> None:
    deps = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]["train"]["deps"]
    assert {"conf/config.yaml", "conf/agent", "conf/task"} <= set(deps)


def test_report_stage_depends_on_exactly_what_the_report_imports() -> None:
    needed = import_closure(["shiftnorm.report.cli"])
    assert SRC / "shiftnorm/paper.py" in needed  # the paper's figures the report states
    assert _rel(stage_sources("report")) == _rel(needed)


def test_the_import_graph_sees_imports_inside_functions() -> None:
    # pipeline.train_cell imports shiftnorm.train inside the function: that must count
    assert SRC / "shiftnorm/train.py" in import_closure(["shiftnorm.pipeline.cli"])
    assert SRC / "shiftnorm/bench/cli.py" not in import_closure(["shiftnorm.pipeline.cli"])

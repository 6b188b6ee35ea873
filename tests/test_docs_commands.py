"""Every command in README.md and docs/*.md is checked here, run by a named test or smoke, or listed as
untested here.

- ``shiftnorm-train`` lines compose through Hydra (``hydra/launcher=...`` included) and validate
  (without this machine's memory check); a multirun's comma lists are checked at each value.
- ``shiftnorm-eval``, ``shiftnorm-pipeline``, ``shiftnorm-bench`` and ``shiftnorm-learn-check``
  lines parse with the command's own parser; ``shiftnorm-pipeline params`` lines compose.
- ``make`` lines name a target of the Makefile.
- Every other command is in RUN_BY, with the test or script that runs it (which must name its
  program and subcommand), or in UNTESTED, with the reason.

Blocks fenced as ```text (output, diagrams) are not commands. Placeholders in ``<...>`` stand for
the reader's values and are replaced by a dummy.
"""

from __future__ import annotations

import itertools
import re
import shlex
from pathlib import Path

import pytest
from omegaconf import open_dict

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# (program, subcommand) -> the file that runs it for real
RUN_BY = {
    ("mlflow", "ui"): "tests/test_readme_recipes.py",
    ("mlflow", "server"): "scripts/cluster/up.sh",
    ("dvc", "repro"): "scripts/repro_smoke.sh",
    ("dvc", "commit"): "scripts/cluster/smoke.sh",
    ("dvc", "metrics"): "scripts/repro_smoke.sh",
    ("dvc", "plots"): "scripts/repro_smoke.sh",
    ("shiftnorm-report", None): "dvc.yaml",
    ("docker", "build"): "scripts/docker/build_image.sh",
    ("docker", "run"): "scripts/docker/run_smoke.sh",
    ("export", None): "scripts/cluster/smoke.sh",
    ("bash", "scripts/gpu_wheels.sh"): "tests/test_gpu_check.py",
    ("bash", "scripts/gpu_check.sh"): "tests/test_gpu_check.py",
}
# (program, subcommand) -> why no test here runs it
UNTESTED = {
    (
        "sudo",
        "apt-get",
    ): "installs system packages; CI's machine has them (scripts/cluster/up.sh runs apt-get)",
    ("createdb", None): "needs a PostgreSQL user that owns the database; the cluster smoke uses initdb",
    ("sbatch", None): "a multi-node submission script; the cluster smoke submits through submitit",
    ("apptainer", None): "no Apptainer here (docs/cluster.md marks it untested)",
    ("singularity", None): "no Apptainer here",
    (
        "mkdir",
        None,
    ): "the Docker smoke makes its data folder with mktemp, then chowns it as docs/docker.md does",
}
# a word in the command -> why no test here runs that command
UNTESTED_IF = {
    "--gpus": "no GPU here",
    "VARIANT=cuda": "the CUDA image has not been built here",
    "trainer.accelerator=gpu": "no GPU here (its config is checked like any other)",
}
ARGPARSE_CLIS = {
    "shiftnorm-pipeline": ("shiftnorm.pipeline.cli", "build_parser"),
    "shiftnorm-bench": ("shiftnorm.bench.cli", "parse_args"),
    "shiftnorm-learn-check": ("shiftnorm.learn_check", "parse_args"),
}


def doc_commands() -> list[tuple[str, int, str]]:
    """(file, line, command) of every command line in the docs' command blocks."""
    found = []
    for path in DOCS:
        lines = path.read_text().split("\n")
        i = 0
        while i < len(lines):
            if not lines[i].startswith("```"):
                i += 1
                continue
            fence, start = lines[i], i + 1
            i += 1
            body = []
            while not lines[i].startswith("```"):
                body.append((i + 1, lines[i]))
                i += 1
            i += 1
            if fence.strip() not in ("```", "```sh", "```bash", "```console"):
                continue
            pending, first = "", None
            for number, line in body:
                first = first or number
                if line.rstrip().endswith("\\"):
                    pending += line.rstrip()[:-1] + " "
                    continue
                command = re.sub(r"\s+#\s.*$", "", pending + line).strip()
                if command and not command.startswith("#"):
                    found.append((str(path.relative_to(ROOT)), first or start, command))
                pending, first = "", None
    return found


def _words(command: str) -> list[str]:
    command = re.sub(r"\$\([^)]*\)", "", command)  # a command substitution: the reader's shell runs it
    command = re.sub(r"<[^<>]*>", "X", command)  # a placeholder for the reader's value
    words = shlex.split(command.split("&&")[0])
    while words and re.match(r"^[A-Z_]+=", words[0]):  # VAR=value before the program
        words = words[1:]
    return words


def _program(words: list[str]) -> str:
    return words[0].removeprefix(".venv/bin/").removeprefix("$(BIN)/")


def _check_train(args: list[str]) -> None:
    from shiftnorm.config.compose import compose_config
    from shiftnorm.config.validate import validate

    overrides = [a for a in args if a not in ("-m", "--multirun", "--cfg", "job", "--help")]
    choices = []
    for o in overrides:
        key, _, value = o.partition("=")
        sweep = "," in value and not value.startswith(("[", "{", "'", '"'))
        choices.append([f"{key}={v}" for v in value.split(",")] if sweep else [o])
    for combo in itertools.product(*choices):
        cfg = compose_config(list(combo), return_hydra_config=True)
        with open_dict(cfg):
            del cfg["hydra"]
        validate(cfg, on_this_machine=False)


def check_command(command: str) -> None:
    words = _words(command)
    program, rest = _program(words), words[1:]
    if program == "shiftnorm-train":
        _check_train(rest)
    elif program == "shiftnorm-eval":
        from shiftnorm.evaluate import parse

        if "--help" not in rest:
            parse(rest)
    elif program in ARGPARSE_CLIS:
        import importlib

        module, name = ARGPARSE_CLIS[program]
        parser = getattr(importlib.import_module(module), name)
        args = parser().parse_args(rest) if name == "build_parser" else parser(rest)
        if program == "shiftnorm-pipeline" and args.command == "params":
            from shiftnorm.pipeline.cli import compose_params

            compose_params(args.overrides)
    elif program == "make":
        targets = set(re.findall(r"^([\w-]+):", (ROOT / "Makefile").read_text(), re.M))
        named = [w for w in rest if "=" not in w and not w.startswith("-")]
        assert named and set(named) <= targets, f"make {' '.join(named)}: not a Makefile target"
    elif any(w in UNTESTED_IF for w in words):
        return
    else:
        sub = rest[0] if rest and not rest[0].startswith("-") else None
        for key in ((program, sub), (program, None)):
            if key in UNTESTED:
                return
            if key in RUN_BY:
                runner = (ROOT / RUN_BY[key]).read_text()
                assert all(w in runner for w in key if w), f"{RUN_BY[key]} does not run {key}"
                return
        raise AssertionError(f"{program} {sub or ''}: not run by any test; add it to RUN_BY or UNTESTED")


COMMANDS = doc_commands()


def test_the_docs_have_commands_and_every_program_is_known():
    programs = {_program(_words(c)) for _, _, c in COMMANDS}
    assert {"shiftnorm-train", "shiftnorm-eval", "make", "mlflow", "dvc"} <= programs
    assert len(COMMANDS) > 40


@pytest.mark.parametrize(("doc", "line", "command"), COMMANDS, ids=[f"{d}:{n}" for d, n, _ in COMMANDS])
def test_a_documented_command_is_checked(doc, line, command):
    check_command(command)


def test_a_stale_command_fails():
    """The checks can fail: the old shiftnorm-eval syntax, an unknown key, a missing make target."""
    for stale in (
        ".venv/bin/shiftnorm-eval checkpoint=<.ckpt> task.name=cartpole_balance",
        ".venv/bin/shiftnorm-train agent=drqv2 trainer.acelerator=gpu",
        "make trian",
        "rsync -a runs/ elsewhere/",
    ):
        with pytest.raises(Exception):  # noqa: B017 - each command fails its own way
            check_command(stale)

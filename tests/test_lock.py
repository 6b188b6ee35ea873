"""requirements/*.txt (``make lock``) agree with pyproject.toml and with what is installed.

The lock is what makes two runs a month apart use the same libraries: ``make install`` installs
requirements/cpu-dev.txt with hashes checked, so the environment the tests run in must be exactly it.
"""

from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
LOCKS = ("cpu-dev", "cpu", "cuda")
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^\]]*\])?==(\S+)")


def locked(name: str) -> dict[str, tuple[str, int]]:
    """package -> (version, number of hashes) of requirements/<name>.txt."""
    out, current = {}, None
    for line in (ROOT / "requirements" / f"{name}.txt").read_text().splitlines():
        match = PIN.match(line)
        if match:
            current = canonicalize_name(match.group(1))
            out[current] = (match.group(2), 0)
        elif line.strip().startswith("--hash=sha256:") and current:
            version, hashes = out[current]
            out[current] = (version, hashes + 1)
    return out


def declared(extras: tuple[str, ...]) -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in extras:
        reqs += project["optional-dependencies"][extra]
    return [Requirement(r) for r in reqs]


@pytest.mark.parametrize(("lock", "extras"), [("cpu-dev", ("dev", "server")), ("cpu", ()), ("cuda", ())])
def test_every_declared_dependency_is_locked_within_its_range_with_hashes(lock, extras):
    pins = locked(lock)
    for req in declared(extras):
        name = canonicalize_name(req.name)
        assert name in pins, f"{req} is not in requirements/{lock}.txt: run make lock"
        version = pins[name][0]
        inside = req.specifier.contains(Version(version), prereleases=True)
        assert inside, f"{lock}: {name}=={version} is outside {req}"
    unhashed = sorted(n for n, (_, hashes) in pins.items() if hashes == 0)
    assert unhashed == [], f"requirements/{lock}.txt pins without a hash: {unhashed}"


def test_the_locks_share_one_version_of_every_package():
    dev, cpu, cuda = (locked(n) for n in LOCKS)
    assert {n: v for n, (v, _) in cpu.items()} == {n: dev[n][0] for n in cpu}  # runtime: a subset of dev
    shared = (set(cuda) & set(cpu)) - {"torch"}
    assert {n: cuda[n][0] for n in shared} == {n: cpu[n][0] for n in shared}
    assert dev["torch"][0].endswith("+cpu") and not cuda["torch"][0].endswith("+cpu")
    assert cuda["torch"][0] == dev["torch"][0].removesuffix("+cpu")


def test_the_installed_environment_is_exactly_the_lock():
    """What `make install` made: every locked package installed at its locked version."""
    wrong = {}
    for name, (version, _) in locked("cpu-dev").items():
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed is None or Version(installed) != Version(version):
            wrong[name] = (installed, version)
    assert wrong == {}, f"installed vs locked (run make install): {wrong}"

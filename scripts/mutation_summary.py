"""Killed/survived mutants per module from mutmut's results (`make mutation`; docs/testing.md).

Reads ``mutmut results --all true`` (lines ``<module>.x<function>__mutmut_<n>: <status>``) and prints
a markdown table per module, then every mutant that was not killed, for docs/testing.md.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

LINE = re.compile(r"^\s*(?P<key>\S+): (?P<status>.+)$")
SPLIT = re.compile(r"\.x(?:ǁ|_)")  # mutmut names functions x_<name> and methods xǁ<Class>ǁ<name>
COLUMNS = ("killed", "survived", "no tests", "timeout", "suspicious", "caught by type check")


def module_of(key: str) -> str:
    return SPLIT.split(key, maxsplit=1)[0]


def row(name: str, c: Counter) -> str:
    other = sum(v for k, v in c.items() if k not in COLUMNS)
    return f"| {name} | {sum(c.values())} | " + " | ".join(str(c[k]) for k in COLUMNS) + f" | {other} |"


def main() -> None:
    mutmut = Path(sys.executable).with_name("mutmut")
    cmd = [str(mutmut), "results", "--all", "true"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    counts: dict[str, Counter] = defaultdict(Counter)
    not_killed: list[tuple[str, str]] = []
    for line in out.stdout.splitlines():
        m = LINE.match(line)
        if not m:
            continue
        key, status = m["key"], m["status"].strip()
        counts[module_of(key)][status] += 1
        if status != "killed":
            not_killed.append((key, status))
    print("| module | mutants | " + " | ".join(COLUMNS) + " | other |")
    print("|---|---|" + "---|" * (len(COLUMNS) + 1))
    total: Counter = Counter()
    for module in sorted(counts):
        total.update(counts[module])
        print(row(module, counts[module]))
    print(row("**all**", total))
    print()
    for key, status in not_killed:
        print(f"- `{key}`: {status}")


if __name__ == "__main__":
    main()

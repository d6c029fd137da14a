"""Every mutant of tools/mutation_check.py still finds its one line: a refactor that moves or
rewords a safety line must move its mutant too, or the claim it pins goes unchecked (the
YAML reader's rewrite of robot_config.py left ``default_ttl_code_1s`` matching nothing)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_mutant_snippet_occurs_exactly_once_and_its_tests_exist() -> None:
    proc = subprocess.run([sys.executable, "tools/mutation_check.py", "--list"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, [line for line in proc.stdout.splitlines()
                                  if "[" in line and "snippet found" not in line]
    assert proc.stdout.count("[snippet found]") >= 50
    for test in {t for line in proc.stdout.splitlines() if line.startswith("  tests: ")
                 for t in line.split()[1:]}:
        assert (REPO / test.split("::")[0]).is_file(), test

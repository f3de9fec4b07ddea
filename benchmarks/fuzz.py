"""The fuzz suite at its long budget: every ``@pytest.mark.fuzz`` property with many more examples.

    .venv/bin/python benchmarks/fuzz.py [--profile long] [--examples N]

``make test`` runs the same properties at the ``ci`` budget (tests/conftest.py:
60 examples each, fixed seed). This runs them with ``HYPOTHESIS_PROFILE=long``
(3000 examples each, a fresh seed every time; ``--examples`` overrides the
count through ``HYPOTHESIS_MAX_EXAMPLES``), collects hypothesis's own
statistics, and writes ``benchmarks/results/fuzz.json``: per property, the
examples that passed, failed and were invalid, and its wall time; quoted by
docs/reliability.md.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

_TEST = re.compile(r"^(tests/\S+::\S+):\s*$")
_COUNTS = re.compile(r"(\d+) passing, (\d+) failing, and (\d+) invalid")


def parse_statistics(text: str) -> dict[str, dict]:
    """hypothesis's ``--hypothesis-show-statistics`` blocks, per test id."""
    found: dict[str, dict] = {}
    current = None
    for line in text.splitlines():
        match = _TEST.match(line.strip())
        if match:
            current = match.group(1)
            continue
        counts = _COUNTS.search(line)
        if counts and current is not None:
            passing, failing, invalid = (int(n) for n in counts.groups())
            entry = found.setdefault(current, {"passing": 0, "failing": 0, "invalid": 0})
            entry["passing"] += passing
            entry["failing"] += failing
            entry["invalid"] += invalid
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="long")
    parser.add_argument("--examples", type=int, default=None)
    options = parser.parse_args(argv)
    env = {**os.environ, "HYPOTHESIS_PROFILE": options.profile}
    if options.examples is not None:
        env["HYPOTHESIS_MAX_EXAMPLES"] = str(options.examples)
    started = time.perf_counter()
    done = subprocess.run(
        [str(ROOT / ".venv" / "bin" / "pytest"), "-m", "fuzz", "-q", "-p", "no:cacheprovider",
         "--hypothesis-show-statistics", "--timeout", "0", "tests"],
        cwd=ROOT, env=env, capture_output=True, text=True,
    )
    seconds = time.perf_counter() - started
    output = done.stdout + done.stderr
    properties = parse_statistics(output)
    summary = [line for line in output.splitlines() if re.search(r"\d+ (passed|failed)", line)]
    report = {
        "command": "python benchmarks/fuzz.py" + (f" --examples {options.examples}" if options.examples else ""),
        "profile": options.profile,
        "pytest_exit": done.returncode,
        "pytest_summary": summary[-1] if summary else "",
        "wall_s": round(seconds, 1),
        "examples_passing": sum(p["passing"] for p in properties.values()),
        "examples_failing": sum(p["failing"] for p in properties.values()),
        "properties": properties,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "fuzz.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({k: v for k, v in report.items() if k != "properties"}, indent=1))
    if done.returncode != 0:
        print(output[-4000:])
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())

"""Property-based: a damaged run directory gives `entrain stats`/`report` its statistics or one line, exit 2.

Hypothesis picks up to three damages (``run_corpus.HOW``: truncate, empty, a
FIFO, a link to /dev/zero, junk bytes, JSON nested 200 000 deep, a JSON list,
wrong types, nan in a field, removed, a directory, a link loop, another run's
file) of the run's records (``run_corpus.TARGETS``: summary.json,
scene.yaml, particles.h5, stats/ and stats.json, the last written time and
its U and alphaSolid, the mesh's points and owner, transportProperties,
controlDict, ...) and a command; the command, in-process under a 20 s
SIGALRM, must exit 0 with the run's stats.json or exit 2 with one line that
shows no byte of a file (``run_corpus.judged``): never a traceback, never a
hang. The CI budget is the ``ci`` profile's 60 examples on the synthetic run
(tests/conftest.py); the corpus of real runs (``-m system``) takes 25
(``REAL_EXAMPLES``); ``HYPOTHESIS_PROFILE=long`` (``benchmarks/fuzz.py``) is the benchmark.
"""

from __future__ import annotations

import itertools
import shutil

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from run_corpus import HOW, TARGETS, damage, judged, real_runs, synthetic_run, time_limit

from workflow.cli import cli

pytestmark = pytest.mark.fuzz

HANG_S = 20.0
REAL_EXAMPLES = 25 if settings.default.max_examples <= 60 else settings.default.max_examples // 10
"""Examples on the real runs: 25 at the CI budget (about 1 s each), a tenth of the long one's."""
_COUNTER = itertools.count()

DAMAGE = st.lists(st.tuples(st.sampled_from(TARGETS), st.sampled_from(HOW)), min_size=1, max_size=3)
COMMAND = st.sampled_from(["stats", "report"])


def _with_stats(run_dir):
    from click.testing import CliRunner

    result = CliRunner().invoke(cli, ["stats", str(run_dir), "--quiet"])
    assert result.exit_code == 0, result.output
    return run_dir


@pytest.fixture(scope="module")
def synthetic_corpus(tmp_path_factory):
    base = tmp_path_factory.mktemp("records-corpus")
    return {"fixed": _with_stats(synthetic_run(base / "fixed")),
            "other": _with_stats(synthetic_run(base / "other", layers=5, rows=4, scene_name="moving-sphere"))}


def _damaged_run_answers(corpus, work, damages, command):
    from click.testing import CliRunner

    run_dir = work / f"run{next(_COUNTER)}"
    shutil.copytree(corpus["fixed"], run_dir, symlinks=True)
    try:
        for target, how in damages:
            try:
                damage(run_dir, target, how, corpus["other"])
            except (OSError, ValueError):  # the target went with an earlier damage (its directory removed)
                continue
        argv = [command, str(run_dir), "--quiet", *(["--reference", "ji2013"] if command == "report" else [])]
        with time_limit(HANG_S):
            result = CliRunner().invoke(cli, argv)
        return judged(result, run_dir, command)
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)


@given(damages=DAMAGE, command=COMMAND)
def test_a_damaged_synthetic_run_gives_its_statistics_or_one_line(synthetic_corpus, tmp_path_factory, damages,
                                                                  command):
    work = tmp_path_factory.getbasetemp() / "records-work"
    work.mkdir(exist_ok=True)
    assert _damaged_run_answers(synthetic_corpus, work, damages, command) in ("ok", "refused")


@pytest.fixture(scope="module")
def real_corpus(tmp_path_factory):
    return real_runs(tmp_path_factory.mktemp("records-real"))


@pytest.mark.system
@settings(max_examples=REAL_EXAMPLES)
@given(damages=DAMAGE, command=COMMAND)
def test_a_damaged_real_run_gives_its_statistics_or_one_line(real_corpus, tmp_path_factory, damages, command):
    work = tmp_path_factory.getbasetemp() / "records-real-work"
    work.mkdir(exist_ok=True)
    assert _damaged_run_answers(real_corpus, work, damages, command) in ("ok", "refused")

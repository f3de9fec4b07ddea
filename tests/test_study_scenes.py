"""The reference study's built-in scenes (issue 23): fixed-bed-channel, smooth-channel-dns, ji2013-mini, ji2013.

Unit: each scene loads its committed bed (the recipe the file records is the scene's) and sets what
its header says, as ``entrain check`` computes it: D/d = 0.1, s = 2.65, Re_tau 180 or 1000, the
Shields number on tau_eff (REFERENCE.md section 1), the grid in wall units, the schedule in
T = d / u_tau, and the cost the small scenes are sized by (at most 3 hours on two ranks by the
estimate); ``entrain check ji2013 --np 150`` answers in seconds and ``entrain case ji2013 --np 150``
writes the case and job.slurm.

System (``-m system``): the small bed remade from its scene is the committed one, bit for bit; and
CI runs every new scene, both stages, for a few steps at a tiny size (a 4 D x 4 D x 5 D box, its bed
made by ``entrain bed --out`` in tmp_path), then ``entrain stats`` and ``entrain report``.
"""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path

import pytest
from foamlib import FoamFile
from test_checkpoint_system import entrain

from workflow import phase_costs
from workflow.cli import cli
from workflow.scene import builtin_scenes, load_scene
from workflow.scene.bed_file import read_bed
from workflow.scene.precursor import time_unit
from workflow.scene.precursor_stage import precursor_scene
from workflow.scene.wall_units import wall_units

STUDY_SCENES = ("fixed-bed-channel", "smooth-channel-dns", "ji2013-mini", "ji2013")
"""The built-in scenes of the study; their full size runs for hours (tests/test_stats_every_scene.py leaves them
to this file's tiny runs)."""

BEDS = Path(builtin_scenes()["ji2013"]).parent / "beds"
D = 1e-3  # the spheres' diameter in every study scene, m (the study's dimensional D)
DEPTH = 0.01  # d = 10 D


def _loaded(name: str, *overrides: str):
    scene = load_scene(name, list(overrides))
    return scene, scene.derived


# --------------------------------------------------------------------------- the scenes as sized


@pytest.mark.parametrize("name, bed", [("fixed-bed-channel", "ji2013-mini"), ("ji2013-mini", "ji2013-mini"),
                                       ("ji2013", "ji2013")])
def test_each_bed_scene_reads_its_committed_bed(name, bed):
    scene, derived = _loaded(name)
    contents = read_bed("bed", BEDS / f"{bed}.h5")
    particles = derived.particles
    assert particles.count == len(contents.position)
    # YADE holds the file's fixed spheres; the prescribed backend without a motion holds every sphere
    held = contents.fixed if scene.dem.backend == "yade" else True
    assert (particles.fixed == held).all()
    crest = float((contents.position[:, 2] + contents.diameter / 2).max())
    # reference: the study's bed (REFERENCE.md section 1): crest k = 0.3 d = 3 D, about a third fixed
    # (centres below 0.1 d = 1 D), D/d = 0.1, s = 2.65; the crest, the highest top of a random surface (it
    # grows with the cell: 3.05 D in 15 D x 7.5 D, 3.16 D in 60 D x 40 D), within 6 % of 3 D
    assert crest == pytest.approx(3 * D, rel=0.06)
    assert 0.30 < contents.fixed.mean() < 0.37
    assert (particles.diameter == D).all() and (particles.density / scene.fluid.density == 2.65).all()
    assert scene.domain.max[2] - scene.domain.min[2] == DEPTH


def test_the_fixed_bed_reference_is_the_study_ratio_on_this_bed():
    scene, _ = _loaded("fixed-bed-channel")
    contents = read_bed("bed", BEDS / "ji2013-mini.h5")
    crest = float((contents.position[:, 2] + contents.diameter / 2).max() - scene.domain.min[2])
    # reference: Ji et al. (2013) Table I, y_b = 0.84 k (REFERENCE.md section 1), k this bed's crest; the scene
    # writes the value to 4 digits (a remade bed moves the crest: the value was once left behind)
    assert scene.reference.value == pytest.approx(0.84 * crest, rel=5e-4)
    assert f"{crest * 1e3:.3f} mm" in scene.reference.source


def test_the_full_bed_is_the_study_size():
    contents = read_bed("bed", BEDS / "ji2013.h5")
    # reference: 6355 spheres in 6 d x 4 d (60 D x 40 D), 2-3 layers (REFERENCE.md section 1); within 0.5 %
    assert len(contents.position) == pytest.approx(6355, rel=0.005)
    # 2-3 layers of spheres a diameter thick: the mean surface between 2 D and 3 D above the wall
    assert 2.0 <= contents.report["mean_surface_over_d"] <= 3.0


@pytest.mark.parametrize("name, re_tau, spacing", [("fixed-bed-channel", 180, 2.25), ("smooth-channel-dns", 180, 2.25),
                                                   ("ji2013-mini", 180, 2.25), ("ji2013", 1000, 6.25)])
def test_reynolds_number_and_grid_in_wall_units(name, re_tau, spacing):
    scene, derived = _loaded(name)
    units = wall_units(scene, derived)
    # reference: Re_tau = u_tau d / nu (180, the issue; 1000, the study) and dx+ = Re_tau / 80 or / 160
    # (8 or 16 cells per D at D/d 0.1); to the 4 digits the scene's u_tau and nu are given in
    assert units.re_tau == pytest.approx(re_tau, rel=1e-4)
    for value in (units.dx_plus, units.span_plus, units.wall_plus, units.core_plus):
        assert value == pytest.approx(spacing, rel=1e-4)  # uniform from the wall to the lid: the DNS grid


def test_the_smooth_twin_has_the_fixed_bed_channel_grid_and_flow():
    bed, bed_derived = _loaded("fixed-bed-channel")
    smooth, smooth_derived = _loaded("smooth-channel-dns")
    assert bed_derived.cells_per_axis == smooth_derived.cells_per_axis == (120, 60, 80)
    assert bed.domain == smooth.domain and bed.fluid == smooth.fluid and bed.flow == smooth.flow
    assert smooth_derived.particles.count == 0 and not bed_derived.particles.free.any()  # every sphere held


def test_the_shields_numbers_the_scenes_set():
    mini = _loaded("ji2013-mini")[1].shields
    # reference: REFERENCE.md section 1: at D+ 18 the study's excess (theta / theta_c 1.44-1.66) needs
    # theta about 0.048, on tau_eff = rho u_tau^2 (1 - y_b/d); the scene sets it to 1 %
    assert mini.theta == pytest.approx(0.048, rel=0.01) and 1.44 <= mini.ratio <= 1.7
    full = _loaded("ji2013")[1].shields
    # reference: the study's theta = 0.065 on tau_eff (REFERENCE.md section 1), to 1 %; its D* about 48
    # on tau_eff (docs/statistics.md) and theta_c of Soulsby & Whitehouse 1997 at it
    assert full.theta == pytest.approx(0.065, rel=0.01) and full.d_star == pytest.approx(48.4, abs=0.5)
    assert 1.44 <= full.ratio <= 1.7
    fixed = _loaded("fixed-bed-channel")[1].shields  # the mini's flow over the same bed, held
    assert fixed.u_tau == mini.u_tau and fixed.theta == pytest.approx(mini.theta, rel=1e-12)


@pytest.mark.parametrize("name", ["fixed-bed-channel", "smooth-channel-dns", "ji2013-mini"])
def test_each_small_scene_fits_three_hours_on_two_ranks_by_the_estimate(name):
    scene, derived = _loaded(name)
    precursor = precursor_scene(scene)
    total = phase_costs.total_estimate(derived, 2, precursor)
    # reference: the budget, 3 hours of wall time here (two cores), all stages and phases included
    assert total.cpu_s / 2 <= 3 * 3600
    assert total.memory_bytes < 2 * 2**30  # far below the machine's memory


def _phases_in_t(name: str) -> dict[str, float]:
    scene, derived = _loaded(name)
    unit = time_unit(scene)
    return {phase.name: round((phase.end - phase.start) / unit, 3)
            for phase in phase_costs.phase_costs(scene, derived, precursor_scene(scene))}


def test_the_schedules_in_eddy_turnover_times():
    # reference: the study's schedule (REFERENCE.md section 1): LES 30 T, 20 T spin-up, 10 T fixed-bed
    # statistics, 12 T released; the mini's: a 3 T precursor, >= 2 T released (the issue)
    assert _phases_in_t("ji2013") == {"precursor": 30, "spin-up": 20, "fixed-bed statistics": 10, "released": 12}
    mini = _phases_in_t("ji2013-mini")
    assert mini["precursor"] == 3 and mini["released"] >= 2 and mini["fixed-bed statistics"] > 0
    assert _phases_in_t("fixed-bed-channel")["statistics"] == 3
    assert _phases_in_t("smooth-channel-dns")["statistics"] == 2.5


def test_entrain_check_ji2013_answers_in_seconds(runner):
    start = time.perf_counter()
    result = runner.invoke(cli, ["check", "ji2013", "--np", "150"])
    elapsed = time.perf_counter() - start
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert elapsed < 10  # measured 0.09 s of work; the issue: "in seconds"
    assert "cells               98304000" in out and "cells per axis      960 x 640 x 160" in out
    assert "spheres             6349  (4126 free, 2223 fixed" in out and "markers             4609374" in out
    assert re.search(r"150 ranks 1\.\d+ GiB", out)
    assert re.search(r"^precursor .*= 30 T\): ~\d+ steps, [\d.e+]+ CPU h; 12288000 cells", out, re.MULTILINE)
    for phase in ("spin-up", "fixed-bed statistics", "released"):
        assert re.search(rf"^{phase} .* CPU h$", out, re.MULTILINE), phase
    assert "the study           about 200 000 CPU h (ji2013: 150 cores, two months)" in out


def test_entrain_case_ji2013_writes_the_case_and_the_staged_job(runner, tmp_path):
    out = tmp_path / "ji2013"
    result = runner.invoke(cli, ["case", "ji2013", "--np", "150", "--out", str(out)])
    assert result.exit_code == 0, result.output
    decomposition = FoamFile(out / "case/system/decomposeParDict")
    assert decomposition["numberOfSubdomains"] == 150 and decomposition["simpleCoeffs"]["n"] == [15, 10, 1]
    assert FoamFile(out / "case/system/blockMeshDict")["blocks"][2] == [960, 640, 160]
    # the main stage starts from the precursor's fields, mapped on the cluster: no 98 M-cell field here
    assert sum(path.stat().st_size for path in out.rglob("*") if path.is_file()) < 1 << 20
    job = (out / "job.slurm").read_text()
    assert "#SBATCH --ntasks=150" in job and "Two stages (run.precursor)" in job and '--np "$NP"' in job
    assert load_scene(out / "scene.yaml").run.precursor.cells_per_diameter == 8


# --------------------------------------------------------------------------- system: the bed, the tiny runs


@pytest.mark.system
def test_remaking_the_small_bed_gives_the_committed_positions_bit_for_bit(runner, tmp_path):
    made = runner.invoke(cli, ["bed", "ji2013-mini", "--out", str(tmp_path / "bed.h5"), "--no-figure"])
    assert made.exit_code == 0, made.output
    remade, committed = read_bed("a", tmp_path / "bed.h5"), read_bed("b", BEDS / "ji2013-mini.h5")
    assert remade.position.tobytes() == committed.position.tobytes()  # the same seed, the same bed
    assert remade.fixed.tobytes() == committed.fixed.tobytes() and remade.recipe == committed.recipe


_DT = 5e-5  # s: 3 steps of the main stage, 2 of the precursor
_TINY = [
    "domain.max=[0.004, 0.004, 0.005]", "run.adaptive_time_step=false", "run.max_time_step=null",
    f"run.time_step={_DT}", f"run.end_time={3 * _DT}", f"run.write_interval={_DT}", "run.checkpoint.every=2",
    "run.checkpoint.every_wall=null", f"run.precursor.end_time={2 * _DT}", f"run.average_from={_DT}",
]
_BOX = "mesh.refined_box={min: [0, 0, 0], max: [0.004, 0.004, 0.005]}"
TINY = {  # 4 D x 4 D x 5 D (YADE's periodic cell needs more than 3 D), 6 cells per D
    "fixed-bed-channel": [*_TINY, "mesh.cells_per_diameter=6", _BOX, "run.precursor.cells_per_diameter=6"],
    "smooth-channel-dns": [*_TINY, "mesh.cells=[24, 24, 30]", "run.precursor.cells=[12, 12, 15]"],
    "ji2013-mini": [*_TINY, "mesh.cells_per_diameter=6", "run.precursor.cells_per_diameter=6",
                    f"run.release_time={2 * _DT}"],
    "ji2013": [*_TINY, "mesh.cells_per_diameter=6", _BOX, "run.precursor.cells_per_diameter=6",
               f"run.release_time={2 * _DT}", "run.decomposition=x"],  # its 15 x 10 blocks need 150 ranks
}


def _sets(overrides: list[str]) -> list[str]:
    return [part for item in overrides for part in ("--set", item)]


@pytest.mark.system
@pytest.mark.parametrize("name", STUDY_SCENES)
def test_each_study_scene_runs_both_stages_at_a_tiny_size(runner, name, tmp_path):
    overrides = list(TINY[name])
    if name != "smooth-channel-dns":  # a bed for the tiny cell, made as a user makes one
        bed = tmp_path / "bed.h5"
        overrides.append(f"particles.spheres.0.bed.file={bed}")
        made = runner.invoke(cli, ["bed", name, "--out", str(bed), "--no-figure", *_sets(overrides)])
        assert made.exit_code == 0, made.output
    run_dir = tmp_path / "run"
    done = entrain("run", name, "--out", str(run_dir), "--quiet", *_sets(overrides), timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["stage"] == "main" and summary["steps"] == 3
    assert summary["stages"]["precursor"]["status"] == "completed" and summary["stages"]["precursor"]["steps"] == 2
    released = name in ("ji2013-mini", "ji2013")
    assert [p["name"] for p in summary["phases"]] == (["spin_up", "released"] if released else ["run"])
    assert list((run_dir / "checkpoints").iterdir())  # checkpointed at step 2
    stats = runner.invoke(cli, ["stats", str(run_dir), "--quiet"])
    assert stats.exit_code == 0, stats.output
    body = json.loads((run_dir / "stats/stats.json").read_text())
    assert math.isfinite(body["u_tau"]["used"])
    report = runner.invoke(cli, ["report", str(run_dir), "--reference", "ji2013"])
    assert report.exit_code == 0, report.output

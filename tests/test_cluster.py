"""The Slurm job script of `entrain case`, and the MPI launcher pimpleFoam is started with."""

import os
import stat
import subprocess

import pytest

from adapters.openfoam import OpenFOAMFluid
from workflow.cli import cli
from workflow.cluster import LAUNCHER_VARIABLE, check_launcher, launcher_argv, render_job_script
from workflow.scene import derive, load_scene


def test_the_job_script_has_the_ranks_the_launcher_and_both_ways_to_run(runner, tmp_path):
    out = tmp_path / "big"
    result = runner.invoke(cli, ["case", "moving-sphere", "--np", "4", "--out", str(out),
                                 "--launcher", "srun --mpi=pmix -n {np}"])
    assert result.exit_code == 0, result.stderr
    job = out / "job.slurm"
    text = job.read_text()
    assert job.stat().st_mode & stat.S_IXUSR
    assert "#SBATCH --ntasks=4\n" in text
    assert f"export {LAUNCHER_VARIABLE}='srun --mpi=pmix -n {{np}}'\n" in text
    assert f'exec "$ENTRAIN" run --resume "$RUN" --np "$NP"' in text
    assert f"SCENE={out.resolve() / 'scene.yaml'}\n" in text
    assert (out / "case/system/decomposeParDict").is_file()
    subprocess.run(["bash", "-n", str(job)], check=True)


def _fake_entrain(tmp_path):
    fake = tmp_path / "fake-entrain"
    fake.write_text('#!/bin/bash\necho "$ENTRAIN_MPI_LAUNCHER|$*"\n')
    fake.chmod(0o755)
    return fake


def test_the_job_script_starts_a_run_then_resumes_it_once_a_checkpoint_exists(tmp_path):
    out = tmp_path / "case"
    out.mkdir()
    (out / "job.slurm").write_text(render_job_script("channel", out, 8, "mpirun -np {np}", 3600.0))
    env = {**os.environ, "ENTRAIN": str(_fake_entrain(tmp_path))}
    first = subprocess.run(["bash", str(out / "job.slurm")], env=env, capture_output=True, text=True, check=True)
    run_dir = out.resolve() / "run"
    assert first.stdout == (f"mpirun -np {{np}}|run {out.resolve() / 'scene.yaml'} --out {run_dir} --np 8 "
                            f"--overwrite --max-cpu-hours 216\n")
    (run_dir / "checkpoints" / ".partial-00000100").mkdir(parents=True)  # not sealed: start afresh
    (run_dir / "checkpoints" / ".dem-100.yade").touch()
    unsealed = subprocess.run(["bash", str(out / "job.slurm")], env=env, capture_output=True, text=True, check=True)
    assert unsealed.stdout == first.stdout
    (run_dir / "checkpoints" / "step-00000100").mkdir()
    again = subprocess.run(["bash", str(out / "job.slurm")], env=env, capture_output=True, text=True, check=True)
    # the resume judges its cost like the start (entrain run --resume runs the cost guard)
    assert again.stdout == f"mpirun -np {{np}}|run --resume {run_dir} --np 8 --max-cpu-hours 216\n"


@pytest.mark.parametrize("launcher", ["", "mpirun -np {n}", "mpirun -np {np} pimpleFoam", "srun '", "a {0}"])
def test_bad_launchers_are_refused_in_one_line(runner, tmp_path, launcher):
    out = tmp_path / "x"
    result = runner.invoke(cli, ["case", "moving-sphere", "--np", "2", "--out", str(out), "--launcher", launcher])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"entrain: error: --launcher: got {launcher!r}; accepted: a command")
    assert result.stderr.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("n_procs", ["0", "-3", "1000000"])
def test_bad_ranks_are_refused_in_one_line(runner, tmp_path, n_procs):
    out = tmp_path / "x"
    result = runner.invoke(cli, ["case", "moving-sphere", "--np", n_procs, "--out", str(out)])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"entrain: error: --np: got {n_procs}; accepted: 1 to ")
    assert not out.exists()


def test_the_launcher_variable_sets_how_pimplefoam_starts(monkeypatch):
    scene = load_scene("moving-sphere")
    derived = derive(scene)
    monkeypatch.delenv(LAUNCHER_VARIABLE, raising=False)
    assert OpenFOAMFluid(scene, derived, 2).argv() == ["mpirun", "-np", "2", "--oversubscribe", "pimpleFoam", "-parallel"]
    monkeypatch.setenv(LAUNCHER_VARIABLE, "srun --mpi=pmix -n {np}")
    assert OpenFOAMFluid(scene, derived, 4).argv() == ["srun", "--mpi=pmix", "-n", "4", "pimpleFoam", "-parallel"]
    assert OpenFOAMFluid(scene, derived, 1).argv() == ["pimpleFoam"]  # serial: no launcher
    assert launcher_argv("srun", 3) == ["srun", "pimpleFoam", "-parallel"]
    assert check_launcher("mpirun -np {np} --bind-to core") == ["mpirun", "-np", "{np}", "--bind-to", "core"]

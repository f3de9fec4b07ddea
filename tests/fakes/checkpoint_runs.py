"""Run directories with checkpoints, made without OpenFOAM, and the tree hash a refused resume keeps.

``made_run(root)`` runs the built-in ``moving-sphere`` scene with checkpoints every 3 of its 8
steps through the real coupler, with the fake fluid (tests/fakes/fake_fluid.py) and prescribed
motion, then dresses each checkpoint as pimpleFoam's (``as_pimplefoam``): coupler.json names
pimpleFoam, the time directory holds ``U``, ``p`` and ``phi`` with OpenFOAM's header and the IBM
library's ``uniform/entrainIBM.state`` in the layout of ``core/RestartState.C``, the manifest is
sealed again, the case has a mesh folder. ``summary.json`` then says ``running``, as a coupler
killed by SIGKILL leaves it, so the run can be resumed without a longer end time.

``tree_hash(root)`` digests every entry under ``root``: its relative name, its kind (lstat), a
link's target and a file's bytes (a FIFO is not opened).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
from pathlib import Path

import numpy as np

__all__ = ["made_run", "as_pimplefoam", "reseal", "ibm_state", "foam_file", "tree_hash", "copy_run", "CHECKPOINT_EVERY"]

CHECKPOINT_EVERY = 3
"""moving-sphere's 8 steps: checkpoints at steps 3 and 6."""


def ibm_state(step: int, time_s: float, dt: float, ids, radius, position) -> bytes:
    """``uniform/entrainIBM.state`` as the IBM library writes it (``RestartState::write``): no
    local cells, the spheres at ``position`` at rest, no local spheres."""
    count = len(ids)
    spheres = np.zeros((count, 13), dtype="<i8")
    spheres[:, 0] = np.asarray(ids, dtype="<i8")
    spheres[:, 3] = 3
    values = np.zeros((count, 10), dtype="<f8")
    values[:, 0] = radius
    values[:, 1:4] = position
    spheres[:, [2, *range(4, 13)]] = values.view("<i8")
    return (b"ENTRIBM1" + np.array([step], "<i8").tobytes() + np.array([dt, time_s], "<f8").tobytes()
            + np.array([count], "<i8").tobytes() + spheres.tobytes() + np.zeros(4, "<i8").tobytes())


def foam_file(name: str, body: bytes = b"internalField uniform 0;\n") -> bytes:
    """A field file with OpenFOAM's header naming ``object name``."""
    return (b"FoamFile\n{\n    version 2.0;\n    format binary;\n    class volScalarField;\n"
            b"    object " + name.encode() + b";\n}\n" + body)


def reseal(directory: Path) -> None:
    """Write ``directory``'s manifest afresh over the files it holds now (its step, time and dt kept)."""
    directory = Path(directory)
    manifest = json.loads((directory / "manifest.json").read_text())
    entries = []
    for path in sorted(p for p in directory.rglob("*") if p.is_file() and not p.is_symlink()):
        if path.name == "manifest.json":
            continue
        data = path.read_bytes()
        entries.append({"path": path.relative_to(directory).as_posix(), "bytes": len(data),
                        "sha256": hashlib.sha256(data).hexdigest()})
    manifest["files"] = entries
    (directory / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")


def as_pimplefoam(run_dir: Path) -> None:
    """Each checkpoint of a fake-fluid run dressed as pimpleFoam's (the module's docstring)."""
    run_dir = Path(run_dir)
    for checkpoint in sorted((run_dir / "checkpoints").glob("step-*")):
        coupler = json.loads((checkpoint / "coupler.json").read_text())
        coupler["fluid"] = "pimpleFoam"
        (checkpoint / "coupler.json").write_text(json.dumps(coupler, indent=1) + "\n")
        (time_dir,) = (checkpoint / "fluid").iterdir()
        with np.load(checkpoint / "states.npz") as states:
            ids, radius, position = states["id"], states["radius"], states["position"]
        (time_dir / "uniform" / "entrainIBM.state").write_bytes(
            ibm_state(coupler["step"], coupler["time"], coupler["dt"], ids, radius, position))
        for name in ("U", "p", "phi"):
            (time_dir / name).write_bytes(foam_file(name))
        reseal(checkpoint)
    for folder in ("system", "constant/polyMesh"):
        (run_dir / "case" / folder).mkdir(parents=True, exist_ok=True)
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["status"] = "running"  # as a coupler killed by SIGKILL leaves it
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def made_run(root: Path, name: str = "run") -> Path:
    """moving-sphere run through the coupler with the fake fluid, checkpoints at steps 3 and 6,
    dressed as pimpleFoam's; its run directory."""
    from adapters.prescribed import PrescribedMotion
    from fakes.participants import FakeFluid
    from workflow import rundir
    from workflow.checkpoint import runlock
    from workflow.coupler import run_scene
    from workflow.scene import load_scene
    from workflow.scene.derived import derive

    scene = load_scene("moving-sphere", [f"run.checkpoint.every={CHECKPOINT_EVERY}"])
    derived = derive(scene)
    out = Path(root) / name
    rundir.create(out, "run", False)
    runlock.acquire(out).release()
    particles = PrescribedMotion(derived.particles, time_step=float(derived.time_step),
                                 release_time=scene.run.release_time)
    summary = run_scene(scene, out, fluid=FakeFluid(scene, derived), particles=particles, progress=False,
                        derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    as_pimplefoam(out)
    return out


def tree_hash(root: Path) -> str:
    """A digest of every entry under ``root``: name, kind, link target, file bytes."""
    digest = hashlib.sha256()
    root = Path(root)
    for directory, names, files in os.walk(root):
        names.sort()
        for name in sorted(names + files):
            path = Path(directory) / name
            mode = path.lstat().st_mode
            digest.update(f"{path.relative_to(root).as_posix()}\0{stat.S_IFMT(mode)}\0".encode())
            if stat.S_ISLNK(mode):
                digest.update(os.readlink(path).encode())
            elif stat.S_ISREG(mode):
                digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def copy_run(source: Path, target: Path) -> Path:
    """A copy of a made run (links kept as links)."""
    shutil.copytree(source, target, symlinks=True)
    return target

"""The OpenFOAM v1912 case for ``pimpleFoam`` + ``libentrainIBM.so``.

:func:`render_case` turns a scene and its derived numbers into plain
dictionaries, one per case file; :func:`write_case` writes them with foamlib.
foamlib's ``FoamFile`` serialises nested dictionaries, lists, vectors,
booleans (``yes``/``no``), dimensions and ``uniform`` fields into OpenFOAM's
syntax, and quotes nothing it should not, so no dictionary here is assembled
from text templates; ``tests/test_case.py`` checks that Debian's
``foamDictionary`` parses every file it writes.

Choices made here, for every scene:

- ``ddt Euler`` wherever there are spheres (``solver.time_scheme``; backward
  in a flow without them): the IBM library's direct forcing, f = (U_target - U*) / dt,
  is the Euler form, and its force sum uses d/dt of the velocity inside the
  particle over one step; backward would need a 1.5/dt factor in both and is
  less forgiving of the impulsive start. At CFL 0.5 the first-order time
  error stays below the O(h) error of the immersed boundary.
- ``div(phi,U) Gauss linearUpwind grad(U)``: second order, bounded enough for
  the coarse graded far field.
- The linear solvers as ``solver.pressure`` and ``solver.velocity`` say
  (docs/scene-schema.md; the defaults and the charts behind them in
  docs/accuracy.md, "Solver settings").

The case layout::

    case/
      case.foam                      empty, for ParaView
      0/U, 0/p
      constant/transportProperties   Newtonian, nu
      constant/turbulenceProperties  laminar
      constant/fvOptions             the entrainIBM dictionary (docs/architecture.md)
      system/blockMeshDict           one graded hex block
      system/topoSetDict             only with mesh.refinement_levels: the uniform box's
                                     cells, which refineHexMesh splits 2 x 2 x 2 after blockMesh
      system/controlDict, fvSchemes, fvSolution
      system/decomposeParDict        only with n_procs > 1 (run.decomposition)
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import flowcase
from .safe_read import read_bytes
from .initial_field import initial_velocity
from .scene.flow import boundary_kinds, fluid_moments
from .foam_values import dimensioned, dimensions

if TYPE_CHECKING:
    from .scene.derived import Derived
    from .scene import Scene

__all__ = ["render_case", "write_case", "stale_files", "patch_kinds", "decomposition_blocks", "PATCHES",
           "NUMERICS_FILES"]

PATCHES = ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")
_AXES = "xyz"

# Hex vertex order of blockMesh: bottom face (z min) 0-1-2-3, top 4-5-6-7.
_CORNERS = ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))
# Faces ordered so that their normals point out of the block.
_FACES = {
    "xmin": (0, 4, 7, 3),
    "xmax": (1, 2, 6, 5),
    "ymin": (0, 1, 5, 4),
    "ymax": (3, 7, 6, 2),
    "zmin": (0, 3, 2, 1),
    "zmax": (4, 5, 6, 7),
}

_VELOCITY = {"length": 1, "time": -1}  # dimension sets (``dimensions``)
_KINEMATIC_PRESSURE = {"length": 2, "time": -2}
_KINEMATIC_VISCOSITY = {"length": 2, "time": -1}

CaseFiles = dict[str, dict[str, Any]]

_INDENTED_BLANK = re.compile(r"^[ \t]+\n", re.MULTILINE)


def patch_kinds(scene: Scene) -> dict[str, str]:
    """What each boundary face is: ``inlet``, ``outlet``, ``slip``, ``wall`` or ``cyclic``."""
    # boundaries.* (workflow/scene/flow.py); a periodic face is a cyclic patch
    return {face: "cyclic" if kind == "periodic" else kind for face, kind in scene.derived.boundary_kinds.items()}


def _block_mesh(scene: Scene, derived: Derived) -> dict[str, Any]:
    lo, hi = np.array(scene.domain.min), np.array(scene.domain.max)
    vertices = [[float(lo[a] if c[a] == 0 else hi[a]) for a in range(3)] for c in _CORNERS]
    grading = [
        [list(section) for section in axis.blockmesh_sections()] for axis in derived.grading
    ]
    boundary = []
    kinds = patch_kinds(scene)
    for patch in PATCHES:
        entry: dict[str, Any] = {}
        if kinds[patch] == "cyclic":
            partner = patch[0] + ("max" if patch.endswith("min") else "min")
            entry = {"type": "cyclic", "neighbourPatch": partner}
        elif kinds[patch] == "wall":
            entry = {"type": "wall"}
        else:
            entry = {"type": "patch"}
        entry["faces"] = [list(_FACES[patch])]
        boundary.append((patch, entry))
    return {
        "scale": 1,
        "vertices": vertices,
        "blocks": [
            "hex", list(range(8)), list(derived.cells_per_axis), "simpleGrading", grading,
        ],
        "edges": [],
        "boundary": boundary,
        "mergePatchPairs": [],
    }


def _control_dict(scene: Scene, derived: Derived, library: Path) -> dict[str, Any]:
    if derived.adaptive:
        # The coupler sets every step (the library's setDeltaT from the STATES
        # times): deltaT is the first step; the end lands on run.end_time
        # exactly and is written (writeControl runTime).
        control = _control_dict_fixed(scene, derived, library)
        control.update(
            endTime=scene.run.end_time,
            writeControl="runTime",
            writeInterval=scene.run.write_interval or scene.run.end_time,
            entrainAdaptiveTimeStep=True,
        )
        return control
    return _control_dict_fixed(scene, derived, library)


def _control_dict_fixed(scene: Scene, derived: Derived, library: Path) -> dict[str, Any]:
    if scene.run.write_interval is None:
        write_every = derived.steps
    else:
        write_every = max(1, round(scene.run.write_interval / derived.time_step))
    return {
        "application": "pimpleFoam",
        "startFrom": "startTime",
        "startTime": 0,
        "stopAt": "endTime",
        "endTime": derived.steps * derived.time_step,
        "deltaT": derived.time_step,
        "writeControl": "timeStep",
        "writeInterval": int(write_every),
        "purgeWrite": 0,
        # Binary at full precision: exact restarts (checkpoints, docs/reliability.md)
        # and a quarter of the ASCII size; the time names keep 12 digits
        "writeFormat": "binary",
        "writePrecision": 17,
        "writeCompression": False,
        "timeFormat": "general",
        "timePrecision": 12,
        "adjustTimeStep": False,
        "runTimeModifiable": False,
        "libs": [f'"{Path(library).resolve()}"'],
        # ESI's profiling: the pressure and velocity solve times in
        # <time>/uniform/profiling, read by workflow/timesplit.py
        "profiling": {"active": True, "cpuInfo": False, "memInfo": False, "sysInfo": False},
        # The library requires the key (no default in C++): the coupler's
        # STATES times set the step only when true (_control_dict)
        "entrainAdaptiveTimeStep": False,
        **({"functions": functions} if (functions := flowcase.function_objects(scene)) else {}),
    }


def write_resumed_control_dict(
    scene: Scene, derived: Derived, case_dir: Path, library: Path, delta_t: float | None = None
) -> None:
    """``system/controlDict`` of a resumed run: the scene's (its end_time may have grown),
    starting from the latest time left in the case, and with ``delta_t`` (an adaptive run's
    next step, which the library's setDeltaT had set) as deltaT."""
    control = _control_dict(scene, derived, library)
    control["startFrom"] = "latestTime"
    if delta_t is not None:
        control["deltaT"] = float(delta_t)
    _write(Path(case_dir) / "system/controlDict", control)


def time_scheme(scene: Scene) -> str:
    """solver.time_scheme resolved: auto is Euler with spheres (the IBM's form), backward without
    (second order: Euler's damping, |1 / (1 + i w dt)| per step, killed the turbulence of the
    Re_tau 180 channel on its LES grid; OpenFOAM's channel395 runs backward too)."""
    chosen = scene.solver.time_scheme
    if chosen == "auto":
        return "Euler" if scene.particles.spheres else "backward"
    return chosen


def _fv_schemes(scene: Scene) -> dict[str, Any]:
    return {
        "ddtSchemes": {"default": time_scheme(scene)},
        "gradSchemes": {"default": ("Gauss", "linear")},
        "divSchemes": {
            "default": "none",
            "div(phi,U)": ("Gauss", "linearUpwind", "grad(U)"),
            "div((nuEff*dev2(T(grad(U)))))": ("Gauss", "linear"),
        },
        "laplacianSchemes": {"default": ("Gauss", "linear", "corrected")},
        "interpolationSchemes": {"default": "linear"},
        "snGradSchemes": {"default": "corrected"},
    }


def _pressure_solver(spec: Any, rel_tol: float) -> dict[str, Any]:
    entry: dict[str, Any] = {"solver": spec.solver, "tolerance": spec.tolerance, "relTol": rel_tol}
    if spec.solver == "GAMG":
        entry.update(smoother=spec.smoother, nCellsInCoarsestLevel=spec.n_cells_coarsest)
    elif spec.preconditioner == "GAMG":
        entry["preconditioner"] = {
            "preconditioner": "GAMG", "smoother": spec.smoother,
            "nCellsInCoarsestLevel": spec.n_cells_coarsest, "tolerance": 0, "relTol": 0,
        }
    else:
        entry["preconditioner"] = spec.preconditioner
    return entry


def _velocity_solver(spec: Any, rel_tol: float) -> dict[str, Any]:
    # maxIter: on a nearly uniform velocity field (the far field of every
    # drag case) the normalised Ux residual floors near 1e-4 by round-off,
    # and the default 1000 sweeps would run in every solve (measured: the
    # same residual after 20 and 1000 sweeps, four times the step time).
    # Converging solves need about 10 sweeps.
    entry: dict[str, Any] = {"solver": spec.solver}
    if spec.solver == "smoothSolver":
        entry["smoother"] = spec.smoother
    else:
        entry["preconditioner"] = "DILU"
    entry.update(tolerance=spec.tolerance, relTol=rel_tol, maxIter=spec.max_iterations)
    return entry


def _fv_solution(scene: Scene, derived: Derived) -> dict[str, Any]:
    p, u = scene.solver.pressure, scene.solver.velocity
    pimple: dict[str, Any] = {
        "nOuterCorrectors": derived.n_outer_correctors,
        "nCorrectors": derived.n_correctors,
        "nNonOrthogonalCorrectors": 0,
        "momentumPredictor": scene.solver.momentum_predictor,
        "consistent": scene.solver.consistent,
    }
    if "outlet" not in patch_kinds(scene).values():  # no fixed pressure anywhere
        pimple.update({"pRefCell": 0, "pRefValue": 0})
    return {
        "solvers": {
            # v1912's pimpleFoam selects pFinal for the last PISO corrector of
            # every outer corrector, UFinal in the final outer corrector
            "p": _pressure_solver(p, p.relative_tolerance),
            "pFinal": _pressure_solver(p, p.final_relative_tolerance),
            "U": _velocity_solver(u, u.relative_tolerance),
            "UFinal": _velocity_solver(u, u.final_relative_tolerance),
            # the k equation of the kEqn LES models: as the velocity
            **({"k": _velocity_solver(u, u.relative_tolerance),
                "kFinal": _velocity_solver(u, u.final_relative_tolerance)} if flowcase.needs_k(scene) else {}),
        },
        "PIMPLE": pimple,
    }


def decomposition_blocks(scene: Scene, derived: Derived, n_procs: int) -> tuple[int, int, int] | None:
    """The blocks per axis of ``run.decomposition`` on ``n_procs`` ranks (None: scotch).

    Raises ``ValueError`` (one line naming ``--np`` or ``run.decomposition``)
    when the ranks do not fit: a slab or block must hold at least one cell.
    """
    choice = scene.run.decomposition
    cells = [int(c) for c in derived.cells_per_axis]
    if choice == "scotch":
        most, why = cells[0] * cells[1] * cells[2], "run.decomposition scotch: one cell per rank at least"
    elif isinstance(choice, str):
        axis = _AXES.index(choice)
        most, why = cells[axis], f"run.decomposition {choice}: the mesh splits into slabs across {choice}"
    else:
        most, why = cells[0] * cells[1] * cells[2], f"run.decomposition {list(choice)}"
    if not 1 <= n_procs <= most:
        raise ValueError(f"--np: got {n_procs}; accepted: 1 to {most} ({why})")
    if choice == "scotch":
        return None
    if isinstance(choice, str):
        blocks = [1, 1, 1]
        blocks[_AXES.index(choice)] = n_procs
        return (blocks[0], blocks[1], blocks[2])
    blocks = tuple(int(b) for b in choice)
    if blocks[0] * blocks[1] * blocks[2] != n_procs:
        raise ValueError(
            f"run.decomposition: got {list(blocks)}; accepted: blocks whose product is --np ({n_procs})"
        )
    for axis in range(3):
        if blocks[axis] > cells[axis]:
            raise ValueError(
                f"run.decomposition: got {list(blocks)}; accepted: at most {cells[axis]} blocks across "
                f"{_AXES[axis]} (its cells)"
            )
    return (blocks[0], blocks[1], blocks[2])


def _decompose(n_procs: int, blocks: tuple[int, int, int] | None) -> dict[str, Any]:
    # simple: even blocks of cells; scotch: graph partitioning, fewest
    # processor faces, for meshes whose particles gather on one side
    if blocks is None:
        return {"numberOfSubdomains": n_procs, "method": "scotch"}
    return {
        "numberOfSubdomains": n_procs,
        "method": "simple",
        "simpleCoeffs": {"n": list(blocks), "delta": 0.001},
    }


def _fv_options(scene: Scene, derived: Derived) -> dict[str, Any]:
    box_lo, box_hi = derived.refined_box
    return {
        **flowcase.drive_options(scene),  # before the IBM: meanVelocityForce corrects U first
        "entrainIBM": {
            "type": "entrainIBM",
            "active": True,
            "fields": ["U"],
            "rhoFluid": scene.fluid.density,
            "kernel": scene.ibm.kernel,
            "forcingIterations": scene.ibm.forcing_iterations,
            "fluidMoments": fluid_moments(scene),
            "retraction": scene.ibm.retraction,
            "internalFluid": scene.ibm.internal_fluid,
            "probeOffset": [float(v) for v in scene.ibm.probe_offset],
            "cellSize": derived.cell_size,
            # no: a scene without spheres on a stretched mesh.cells mesh (no lattice;
            # a STATES message with a sphere then fails the run)
            "uniformBox": bool(derived.uniform_box),
            "uniformBoxMin": [float(v) for v in box_lo],
            "uniformBoxMax": [float(v) for v in box_hi],
            "domainMin": [float(v) for v in scene.domain.min],
            "domainMax": [float(v) for v in scene.domain.max],
            "periodicAxes": [a for a, p in zip(_AXES, scene.domain.periodic) if p],
            "exchangeTimeout": scene.coupling.timeout,
            "courantLimit": scene.run.max_courant or 0,
        }
    }


def _initial_fields(scene: Scene, derived: Derived) -> tuple[dict[str, Any], dict[str, Any]]:
    inflow = scene.flow.inflow_velocity or 0.0
    velocity = np.array([inflow, 0.0, 0.0])
    internal = initial_velocity(scene, derived)  # a turbulent start's cell values, else None
    u_patches: dict[str, Any] = {}
    p_patches: dict[str, Any] = {}
    for patch, kind in patch_kinds(scene).items():
        if kind == "cyclic":
            u_patches[patch] = {"type": "cyclic"}
            p_patches[patch] = {"type": "cyclic"}
        elif kind == "inlet":
            u_patches[patch] = {"type": "fixedValue", "value": velocity}
            p_patches[patch] = {"type": "zeroGradient"}
        elif kind == "outlet":
            u_patches[patch] = {"type": "inletOutlet", "inletValue": np.zeros(3), "value": velocity}
            p_patches[patch] = {"type": "fixedValue", "value": 0.0}
        elif kind == "slip":
            u_patches[patch] = {"type": "slip"}
            p_patches[patch] = {"type": "zeroGradient"}
        else:
            u_patches[patch] = {"type": "noSlip"}
            p_patches[patch] = {"type": "zeroGradient"}
    u = {"dimensions": dimensions(_VELOCITY), "internalField": velocity if internal is None else internal,
         "boundaryField": u_patches}
    p = {"dimensions": dimensions(_KINEMATIC_PRESSURE), "internalField": 0.0, "boundaryField": p_patches}
    return u, p


def _numerics(scene: Scene, derived: Derived) -> CaseFiles:
    """The files of ``NUMERICS_FILES``: the mesh, the schemes, the solvers, the IBM."""
    return {
        "system/blockMeshDict": _block_mesh(scene, derived),
        "system/fvSchemes": flowcase.les_schemes(scene, _fv_schemes(scene)),
        "system/fvSolution": _fv_solution(scene, derived),
        "constant/fvOptions": _fv_options(scene, derived),
    }


REFINED_SET = "uniformBox"
"""The cellSet ``system/topoSetDict`` selects and ``refineHexMesh`` splits (mesh.refinement_levels)."""


def _topo_set(derived: Derived) -> dict[str, Any]:
    """The cells of blockMesh's mesh whose centres lie in the uniform box (its faces are
    blockMesh's faces, so no centre lies on them)."""
    box_lo, box_hi = derived.refined_box
    return {"actions": [{
        "name": REFINED_SET, "type": "cellSet", "action": "new", "source": "boxToCell",
        "boxes": [[float(v) for v in box_lo], [float(v) for v in box_hi]],
    }]}


def render_case(scene: Scene, derived: Derived, library: Path, n_procs: int = 1) -> CaseFiles:
    """Every case file as a plain mapping, keyed by its path inside the case."""
    blocks = decomposition_blocks(scene, derived, n_procs)  # refuses ranks that do not fit
    u, p = _initial_fields(scene, derived)
    files: CaseFiles = {
        **_numerics(scene, derived),
        "system/controlDict": _control_dict(scene, derived, library),
        "constant/transportProperties": {
            "transportModel": "Newtonian",
            "nu": dimensioned(scene.fluid.kinematic_viscosity, _KINEMATIC_VISCOSITY, "nu"),
        },
        "constant/turbulenceProperties": flowcase.turbulence_properties(scene),
        "0/U": u,
        "0/p": p,
        **flowcase.turbulence_fields(scene, patch_kinds(scene)),
    }
    if n_procs > 1:
        files["system/decomposeParDict"] = _decompose(n_procs, blocks)
    if derived.refinement_levels:
        files["system/topoSetDict"] = _topo_set(derived)
    return files


def _write(path: Path, entries: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    from foamlib import FoamFieldFile, FoamFile  # deferred: see workflow/foam_values.py

    field = path.parent.name == "0"
    with (FoamFieldFile(path) if field else FoamFile(path)) as foam_file:
        for keyword, value in entries.items():
            foam_file[keyword] = value
    # foamlib 1.7 puts an indented blank line before each entry of a
    # dictionary nested three deep; drop those lines (layout only).
    text = path.read_text(encoding="ascii")
    path.write_text(_INDENTED_BLANK.sub("", text), encoding="ascii")


_NUMERICS_FILE_BYTES = 16 << 20  # blockMeshDict of a graded mesh is the largest: kilobytes
NUMERICS_FILES = ("system/blockMeshDict", "system/fvSchemes", "system/fvSolution", "constant/fvOptions")
"""The case files that hold the mesh and the numerics (``stale_files`` compares them)."""


def stale_files(case_dir: Path, scene: Scene, derived: Derived) -> list[str]:
    """The files of ``NUMERICS_FILES`` in ``case_dir`` that ``scene`` would write otherwise today.

    A file the case does not hold is not compared. The texts are compared as
    ``write_case`` writes them (the same writer, in a scratch directory): a
    changed default or ``auto`` rule (the PISO correctors, a tolerance, the
    mesh grading) shows here while the scene's own keys stay the same.
    """
    case_dir = Path(case_dir)
    files = _numerics(scene, derived)
    stale = []
    with tempfile.TemporaryDirectory(prefix="entrain-case-") as scratch:
        for relative in NUMERICS_FILES:
            stored = case_dir / relative
            if not stored.is_file():
                continue
            fresh = Path(scratch) / relative
            _write(fresh, files[relative])
            # a kept run's file, judged before it is read (a case dictionary is kilobytes)
            kept = read_bytes(stored, str(stored), _NUMERICS_FILE_BYTES, "a case dictionary entrain wrote")
            if fresh.read_bytes() != kept:
                stale.append(relative)
    return stale


def write_case(scene: Scene, derived: Derived, case_dir: Path, library: Path, n_procs: int = 1) -> None:
    """Write the OpenFOAM case of ``scene`` into ``case_dir`` (created if needed).

    ``library`` is the IBM library, loaded by absolute path from controlDict;
    it need not exist yet. Raises ``ValueError`` for an ``n_procs`` the mesh
    cannot be split into.
    """
    case_dir = Path(case_dir)
    files = render_case(scene, derived, library, n_procs)
    for relative, entries in files.items():
        _write(case_dir / relative, entries)
    if n_procs == 1:
        (case_dir / "system/decomposeParDict").unlink(missing_ok=True)
    (case_dir / "case.foam").touch()

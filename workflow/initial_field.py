"""A turbulent start: a mean channel profile plus divergence-free, seeded perturbations.

Random large-scale modes alone decay at Re_tau 180 before they break down
(measured: v_rms fell from 4.6 to 0.01 u_tau within 10 delta / u_tau and the
flow relaminarised), so the start also carries the near-wall structures of
de Villiers' ``perturbU`` (PhD thesis, Imperial College 2006; the channel395
practice): streamwise streaks u' = A U_b (y+/40) exp(-sigma y+^2 + 1/2) cos(beta z+ + phi),
spaced about 200 wall units across the span, and a spanwise waviness
w' = (A/2) U_b (y+/40) exp(-sigma y+^2 + 1/2) sin(alpha x+ + psi), about 500 wall
units long, sigma = 0.00055 (the peak at y+ = 30). u' varies only across the
span and w' only along x, so both are exactly divergence-free. Streaks and waves
alone did not break down either on the 32 x 32 x 20 LES grid (v_rms fell to
0.04 u_tau), so streamwise vortex pairs (peak v' = A U_b / 3 at y+ 25),
modulated along x, sit under them (``near_wall_structures``).

``flow.initial: {kind: turbulent, bulk_velocity, amplitude, modes, seed}``
(docs/scene-schema.md). The mean is the 1/7 power law of the distance y to the
nearest no-slip wall, U(y) = (8/7) U_b (y / d)^(1/7), whose mean over the
depth d is U_b (d: the half-height between two walls, the depth under a lid).
The perturbation is the curl of a vector potential A, so it is divergence-free
by construction (to the truncation error of the mesh: the first pressure
corrector removes the rest):

    A_c(x, s, n) = sum over modes of a_c g(n) cos(kx x + ks s + phi_c),   u' = curl A,

with kx, ks whole wavenumbers of the periodic lengths (up to ``modes`` per
axis), random amplitudes and phases from ``numpy.random.default_rng(seed)``,
and g = sin^2(pi eta) across the wall-normal gap (eta from 0 to 1): g and g'
vanish at the walls, so u' = 0 there (no slip), and g vanishes at a lid, so
the normal component does (free slip). The field is scaled so that the
largest |u'| is ``amplitude`` U_b. The same seed gives the same field,
bit for bit, on any machine numpy's generator is the same on.

Cells are numbered as blockMesh numbers the one hex block: x fastest, then
y, then z (checked against OpenFOAM's own cell centres in tests/test_channel.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .scene.flow import bulk_velocity_estimate, dean_friction_velocity, friction_velocity_estimate, wall_distance

if TYPE_CHECKING:
    from .scene import Scene
    from .scene.derived import Derived

__all__ = ["initial_velocity", "cell_centres", "perturbation"]

_CHUNK = 1 << 18  # cells per block of the mode sums (memory ~ chunk x modes x 8 bytes)


def cell_centres(derived: Derived) -> list[np.ndarray]:
    """The cell-centre coordinates along each axis (nx, ny, nz of them)."""
    out = []
    for grading in derived.grading:
        nodes = grading.nodes()
        out.append(0.5 * (nodes[1:] + nodes[:-1]))
    return out


def _profile_and_shape(scene: Scene, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U/U_b, g, g') along the wall-normal axis at the centres n."""
    axis, _ = scene.derived.wall_normal  # type: ignore[misc]  # checked by the scene
    lo, hi = scene.domain.min[axis], scene.domain.max[axis]
    gap = hi - lo
    depth = float(scene.derived.depth)  # type: ignore[arg-type]
    mean = (8.0 / 7.0) * np.clip(wall_distance(scene, n) / depth, 0.0, 1.0) ** (1.0 / 7.0)
    eta = (n - lo) / gap
    g = np.sin(np.pi * eta) ** 2
    dg = 2 * np.pi / gap * np.sin(np.pi * eta) * np.cos(np.pi * eta)
    return mean, g, dg


def perturbation(scene: Scene, derived: Derived) -> np.ndarray:
    """u' at every cell centre, (cells, 3), before scaling: the curl of the seeded potential."""
    spec = scene.flow.initial
    axis = derived.wall_normal[0]  # type: ignore[index]
    span = 1 if axis == 2 else 2
    centres = cell_centres(derived)
    lengths = np.subtract(scene.domain.max, scene.domain.min)
    rng = np.random.default_rng(spec.seed)
    waves = [(i, j) for i in range(spec.modes + 1) for j in range(-spec.modes, spec.modes + 1) if (i, j) > (0, 0)]
    kx = np.array([2 * np.pi * i / lengths[0] for i, _ in waves])
    ks = np.array([2 * np.pi * j / lengths[span] for _, j in waves])
    # amplitudes fall with the wavenumber (the large eddies carry the energy)
    weight = 1.0 / (1.0 + np.hypot(kx * lengths[0], ks * lengths[span]) / (2 * np.pi))
    a = rng.standard_normal((3, len(waves))) * weight  # components x, s, n of A
    phase = rng.uniform(0, 2 * np.pi, (3, len(waves)))

    _, g, dg = _profile_and_shape(scene, centres[axis])
    # the grid in (x, s, n) order, then put back in blockMesh's (z, y, x) cell order
    x, s = centres[0], centres[span]
    X, S = np.meshgrid(x, s, indexing="ij")  # (nx, ns)
    plane = np.stack([X.ravel(), S.ravel()], axis=1)
    du = np.zeros((plane.shape[0], len(g), 3))
    chunk = max(1, _CHUNK // len(waves))  # plane points per block of the mode sums
    for start in range(0, plane.shape[0], chunk):
        block = plane[start:start + chunk]
        theta = block[:, :1] * kx + block[:, 1:] * ks  # (points, modes)
        cos = [np.cos(theta + phase[c]) for c in range(3)]
        sin = [np.sin(theta + phase[c]) for c in range(3)]
        # with A_c = a_c g(n) cos(theta_c): d/dx -> -kx a_c g sin, d/ds -> -ks a_c g sin, d/dn -> a_c g' cos
        dAn_ds = -(sin[2] * (a[2] * ks)).sum(axis=1)
        dAn_dx = -(sin[2] * (a[2] * kx)).sum(axis=1)
        dAs_dx = -(sin[1] * (a[1] * kx)).sum(axis=1)
        dAx_ds = -(sin[0] * (a[0] * ks)).sum(axis=1)
        As = (cos[1] * a[1]).sum(axis=1)
        Ax = (cos[0] * a[0]).sum(axis=1)
        rows = slice(start, start + len(block))
        du[rows, :, 0] = dAn_ds[:, None] * g - As[:, None] * dg  # dA_n/ds - dA_s/dn
        du[rows, :, 1] = Ax[:, None] * dg - dAn_dx[:, None] * g  # dA_x/dn - dA_n/dx
        du[rows, :, 2] = (dAs_dx - dAx_ds)[:, None] * g  # dA_s/dx - dA_x/ds
    nx, ns, nn = len(x), len(s), len(g)
    field = du.reshape(nx, ns, nn, 3)  # (x, s, n, component: x, s, n)
    velocity = np.zeros_like(field)
    velocity[..., 0] = field[..., 0]
    velocity[..., span] = field[..., 1]
    velocity[..., axis] = field[..., 2]
    # axes (x, s, n) -> (z, y, x) of the cell numbering
    order = {0: 0, span: 1, axis: 2}
    grid = np.transpose(velocity, (order[2], order[1], order[0], 3))
    return grid.reshape(-1, 3)


_SIGMA = 0.00055  # perturbU's near-wall envelope, 1 / wall units^2
_STREAK_SPACING = 200.0  # wall units across the span
_WAVE_LENGTH = 500.0  # wall units along x
_RANDOM_SHARE = 0.25  # the random modes' peak, as a share of the streaks'


def near_wall_structures(scene: Scene, derived: Derived, bulk: float, u_tau: float) -> np.ndarray:
    """The streaks and the spanwise waviness, (cells, 3), peak streak amplitude x U_b."""
    spec = scene.flow.initial
    axis, walls = derived.wall_normal  # type: ignore[misc]
    span = 1 if axis == 2 else 2
    centres = cell_centres(derived)
    name = "xyz"[axis]
    lo, hi = scene.domain.min[axis], scene.domain.max[axis]
    n = centres[axis]
    y = wall_distance(scene, n)
    nu = scene.fluid.kinematic_viscosity
    y_plus = y * u_tau / nu
    envelope = (y_plus / 40.0) * np.exp(-_SIGMA * y_plus**2 + 0.5)
    lengths = np.subtract(scene.domain.max, scene.domain.min) * u_tau / nu  # in wall units
    streaks = max(1, round(lengths[span] / _STREAK_SPACING))
    waves = max(1, round(lengths[0] / _WAVE_LENGTH))
    rng = np.random.default_rng([spec.seed, 1])  # its own stream: the modes' stay as they were
    phi, psi = rng.uniform(0, 2 * np.pi, 2)
    s_unit = (centres[span] - scene.domain.min[span]) / (scene.domain.max[span] - scene.domain.min[span])
    x_unit = (centres[0] - scene.domain.min[0]) / (scene.domain.max[0] - scene.domain.min[0])
    shape = [1, 1, 1]  # (z, y, x) of the cell numbering
    def along(values: np.ndarray, physical: int) -> np.ndarray:
        reshaped = list(shape)
        reshaped[2 - physical] = -1
        return values.reshape(reshaped)
    a = spec.amplitude * bulk
    counts = [len(c) for c in centres]
    grid = (counts[2], counts[1], counts[0])
    u = np.zeros((*grid, 3))
    u[..., 0] = a * along(envelope, axis) * along(np.cos(2 * np.pi * streaks * s_unit + phi), span)
    u[..., span] = 0.5 * a * along(envelope, axis) * along(np.sin(2 * np.pi * waves * x_unit + psi), 0)
    # Streamwise vortex pairs under the streaks, modulated along x so that they are
    # three-dimensional: v' = d(psi)/ds, w' = -d(psi)/dn with
    # psi = (V / beta) f(y) sin(beta s + chi) (1 + sin(alpha x + omega) / 2),
    # f = (y+/25)^2 exp(1 - (y+/25)^2) (f and f' vanish at the wall; f peaks at y+ 25):
    # exactly divergence-free for any x-dependence (dv/dn + dw/ds = psi_sn - psi_ns = 0)
    chi, omega = rng.uniform(0, 2 * np.pi, 2)
    beta = 2 * np.pi * streaks / (scene.domain.max[span] - scene.domain.min[span])
    r = (y_plus / 25.0) ** 2
    f = r * np.exp(1.0 - r)
    dfdy = 2 * r / np.maximum(y, 1e-300) * np.exp(1.0 - r) * (1.0 - r)  # df/dy, y the wall distance
    toward = np.where(n - lo <= hi - n, 1.0, -1.0) if len(walls) == 2 else (1.0 if f"{name}min" in walls else -1.0)
    modulation = along(1.0 + 0.5 * np.sin(2 * np.pi * waves * x_unit + omega), 0)
    v_amp = a / 3.0 / 1.5  # |v'| peaks at a / 3 where the modulation does
    phase = 2 * np.pi * streaks * s_unit + chi
    u[..., axis] = v_amp * along(f, axis) * along(np.cos(phase), span) * modulation
    u[..., span] += -v_amp / beta * along(dfdy * toward, axis) * along(np.sin(phase), span) * modulation
    return u.reshape(-1, 3)


def initial_velocity(scene: Scene, derived: Derived) -> np.ndarray | None:
    """U at every cell for a turbulent start, (cells, 3); None for any other start, and for a scene
    with ``run.precursor`` (its start is the precursor's; this scene's is the precursor's last fields,
    mapped over the rest field written at t = 0)."""
    spec = scene.flow.initial
    if spec.kind != "turbulent" or scene.run.precursor is not None:
        return None
    bulk = spec.bulk_velocity if spec.bulk_velocity is not None else bulk_velocity_estimate(scene)
    u_tau = friction_velocity_estimate(scene) or dean_friction_velocity(
        bulk, float(derived.depth), scene.fluid.kinematic_viscosity)  # type: ignore[arg-type]
    axis = derived.wall_normal[0]  # type: ignore[index]
    mean, _, _ = _profile_and_shape(scene, cell_centres(derived)[axis])
    u = perturbation(scene, derived)
    peak = float(np.abs(u).max())
    if peak > 0:
        u *= _RANDOM_SHARE * spec.amplitude * bulk / peak
    u += near_wall_structures(scene, derived, bulk, u_tau)
    counts = [len(c) for c in cell_centres(derived)]
    shape = (counts[2], counts[1], counts[0])
    profile = np.broadcast_to(
        mean.reshape([-1 if a == axis else 1 for a in (2, 1, 0)]), shape
    ).reshape(-1)
    u[:, 0] += bulk * profile
    return u


# Zero-force system test: a sphere at rest in a closed box of fluid at rest.
# With nothing moving, the hydrodynamic force the IBM reports must be zero
# (gravity and buoyancy are added on the particle side, not in the fluid).
name: sphere-at-rest
description: Sphere at rest in fluid at rest in a closed 6 D box; the hydrodynamic force must be zero
domain:
  min: [-0.03, -0.03, -0.03]
  max: [0.03, 0.03, 0.03]
gravity: [0.0, 0.0, -9.81]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-6
particles:
  defaults:
    diameter: 0.01
    density: 2650.0
    motion: {kind: fixed}
  spheres:
    - position: [0.0, 0.0, 0.0]
mesh:
  cells_per_diameter: 8
dem:
  backend: prescribed
run:
  end_time: 0.005
  time_step: 0.001         # nothing moves, so no CFL number can set it: 5 steps

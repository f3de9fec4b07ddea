# An array of fixed spheres in a uniform stream, for the IBM library's
# parallel tests (tests/test_system_spheres.py): 5 x 2 x 2 spheres 1.4 D
# apart (x = 0, 0.014, ..., 0.056; y, z = +-0.007). Re = 0.1 * 0.01 / 1e-5
# = 100. 3 steps.
name: fixed-spheres
description: An array of 20 fixed spheres D = 10 mm in a stream at Re 100 (3 steps)
domain:
  min: [-0.03, -0.03, -0.03]
  max: [0.09, 0.03, 0.03]
gravity: [0.0, 0.0, 0.0]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-5
flow:
  inflow_velocity: 0.1
particles:
  defaults:
    diameter: 0.01
    density: 2650.0
    motion: {kind: fixed}
  spheres:
    - lattice: {box: {min: [-0.007, -0.014, -0.014], max: [0.063, 0.014, 0.014]}, spacing: 0.014}
mesh:
  cells_per_diameter: 6
  refined_box:             # every sphere of the array, its stencils and a margin
    min: [-0.015, -0.02, -0.02]
    max: [0.075, 0.02, 0.02]
dem:
  backend: prescribed
run:
  end_time: 0.015
  time_step: 0.005

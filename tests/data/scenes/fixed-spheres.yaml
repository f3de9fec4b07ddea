# Several fixed spheres in a uniform stream, for the IBM library's parallel
# tests (tests/test_system_spheres.py): the scene's one particle is the
# first; the test adds the others (a 5 x 2 x 2 array, 1.4 D apart) until the
# scene holds a list of particles. Re = 0.1 * 0.01 / 1e-5 = 100. 3 steps.
name: fixed-spheres
description: An array of fixed spheres D = 10 mm in a stream at Re 100 (3 steps)
domain:
  min: [-0.03, -0.03, -0.03]
  max: [0.09, 0.03, 0.03]
gravity: [0.0, 0.0, 0.0]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-5
flow:
  inflow_velocity: 0.1
particle:
  diameter: 0.01
  density: 2650.0
  position: [0.0, -0.007, -0.007]
  motion: {kind: fixed}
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

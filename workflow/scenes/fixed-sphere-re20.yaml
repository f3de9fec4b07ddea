# A fixed sphere in uniform flow at Re = U D / nu = 0.1 * 0.01 / 5e-5 = 20.
# Validation: the drag coefficient against the Clift-Grace-Weber curve.
name: fixed-sphere-re20
description: Fixed sphere D = 10 mm in uniform flow at Re 20; drag coefficient vs Clift, Grace & Weber
domain:
  # Sphere centre at the origin. 5 D upstream, 12 D downstream (the wake is
  # long at low Re and the outlet must not feel it), half-width 7 D laterally:
  # the free-slip faces act as mirrors, i.e. a square array of spheres 14 D
  # apart (blockage pi/4 / 14^2 = 0.4 %). That confinement is meant to change
  # the drag by less than 2 %; that is checked by the domain-size benchmark
  # (benchmarks/: the drag here against the drag in a wider domain).
  min: [-0.05, -0.07, -0.07]
  max: [0.12, 0.07, 0.07]
  periodic: [false, false, false]
gravity: [0.0, 0.0, 0.0]
fluid:
  density: 1000.0
  kinematic_viscosity: 5.0e-5
flow:
  inflow_velocity: 0.1
particles:
  defaults:
    diameter: 0.01
    density: 2650.0
    motion: {kind: fixed}
  spheres:
    - position: [0.0, 0.0, 0.0]
mesh:
  cells_per_diameter: 12
  # Uniform cells 0.3 D beyond the surface, graded outside. Measured at 8
  # cells per diameter, Re 20: Cd 2.8645 with 0.3 D against 2.8663 with 0.75 D
  # (0.06 %), at half the cells at 16 cells per diameter.
  refinement_margin: 0.3
dem:
  backend: prescribed
run:
  end_time: 1.5            # 15 D / U: the drag is steady to well under 1 % by then at Re 20
  # The steady drag hardly depends on the step (Re 20 at 12 cells per
  # diameter: Cd +0.928 / +0.917 / +0.900 % at largest cell Courant numbers
  # 0.5 / 0.7 / 0.9, solver-courant-re20 in docs/accuracy.md): the coupler keeps
  # it at 0.9, under the stop at run.max_courant = 1.
  adaptive_time_step: true
  cfl: 0.9
reference:
  name: Clift-Grace-Weber standard drag curve at Re 20
  quantity: drag_coefficient
  value: 2.715
  source: Clift, Grace & Weber (1978), standard drag curve
  metric: relative_error

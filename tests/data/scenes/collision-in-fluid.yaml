# Two free spheres D = 10 mm driven head on along x through a viscous liquid,
# and a third, fixed, beside their path (tests/test_system_spheres.py): YADE
# moves the free ones (contact time 2 ms, restitution 0.9), the IBM library
# feels all three. No gravity. Stokes relaxation time rho_p D^2 / (18 mu) =
# 2000 * 1e-4 / (18 * 0.01) = 1.1 s, against the 20 ms of the approach: the
# liquid slows them by a few per cent before they touch.
name: collision-in-fluid
description: Two free spheres collide head on in a viscous liquid beside a fixed one (YADE)
domain:
  min: [-0.03, -0.015, -0.015]
  max: [0.03, 0.025, 0.015]
gravity: [0.0, 0.0, 0.0]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-5
particles:
  defaults:
    diameter: 0.01
    density: 2000.0
  materials:
    glass: {contact_time: 0.002, restitution: 0.9, friction: 0.4}
  spheres:
    - {position: [-0.0062, 0.0, 0.0], initial_velocity: [0.1, 0.0, 0.0]}
    - {position: [0.0062, 0.0, 0.0], initial_velocity: [-0.1, 0.0, 0.0]}
    - {position: [0.0, 0.015, 0.0], fixed: true}
mesh:
  cells_per_diameter: 6
dem:
  backend: yade
run:
  end_time: 0.06
  time_step: 0.001

# A sphere released from rest in a closed box of fluid at rest; YADE moves it.
# rho_p / rho_f = 2 and nu = 1e-4 m2/s: over the first steps the added mass
# dominates, a(0) = (rho_p - rho_f) g / (rho_p + rho_f / 2) = 3.924 m/s2.
name: settling-sphere
description: Sphere D = 10 mm released from rest in a closed 6 D box, moved by YADE (10 steps)
domain:
  min: [-0.03, -0.03, -0.03]
  max: [0.03, 0.03, 0.03]
gravity: [0.0, 0.0, -9.81]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-4
particles:
  defaults:
    diameter: 0.01
    density: 2000.0
  spheres:
    - position: [0.0, 0.0, 0.0]
mesh:
  cells_per_diameter: 8
dem:
  backend: yade
run:
  end_time: 0.005
  time_step: 0.0005        # released from rest: no velocity for the CFL number

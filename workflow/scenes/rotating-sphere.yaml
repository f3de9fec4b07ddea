# A sphere spinning at a constant rate in a closed box of fluid at rest, at a
# rotational Reynolds number omega R^2 / nu = 1 * 0.005^2 / 1e-3 = 0.025.
# Stokes flow: the torque resisting the rotation is 8 pi mu R^3 omega
# = 8 pi * (1000 * 1e-3) * 0.005^3 * 1 = 3.14159e-6 N m (Lamb 1932, art. 334).
# The box walls 3 D from the centre act like a spherical container of radius
# Ro >= 6 R, which raises the torque by the factor 1 / (1 - (R/Ro)^3), at most
# 0.5 %.
name: rotating-sphere
description: Sphere rotating at a constant rate in fluid at rest, Re 0.025; torque vs 8 pi mu R^3 omega
domain:
  min: [-0.03, -0.03, -0.03]
  max: [0.03, 0.03, 0.03]
gravity: [0.0, 0.0, 0.0]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-3
particles:
  defaults:
    diameter: 0.01
    density: 2650.0
    motion: {kind: constant, angular_velocity: [0.0, 0.0, 1.0]}
  spheres:
    - position: [0.0, 0.0, 0.0]
mesh:
  cells_per_diameter: 8
  refinement_margin: 0.3
dem:
  backend: prescribed
run:
  # The flow spreads over the box in ~L^2 / nu = 0.9 s, but the torque is set
  # by the fluid within a few R of the surface (R^2 / nu = 0.025 s); steady
  # to well under 1 % by 0.3 s.
  end_time: 0.3
  time_step: 0.005         # surface speed 5 mm/s: Courant number 0.02
solver:
  n_outer_correctors: 1
reference:
  name: Stokes torque on a rotating sphere, 8 pi mu R^3 omega
  quantity: torque
  value: 3.14159e-6
  source: Lamb (1932), Hydrodynamics, art. 334
  metric: relative_error

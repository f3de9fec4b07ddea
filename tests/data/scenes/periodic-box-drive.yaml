# Box 3 D (D = 10 mm) periodic on every axis, 8 cells per diameter (24^3 cells), one fixed
# sphere at the centre; nu = 1e-2 m2/s and g = 1 m/s2 along x: Re = U D / nu ~ 0.03, and the
# mean flow settles in ~0.02 s (the viscous time of the sphere array), 10 of them in 0.2 s.
# Used by tests/test_system_periodic_box.py and benchmarks/periodic_box_drive.py.
name: periodic-box-drive
description: Fixed sphere in a triply periodic 3 D box under a constant body force
domain: {min: [-0.015, -0.015, -0.015], max: [0.015, 0.015, 0.015], periodic: [true, true, true]}
gravity: [0.0, 0.0, 0.0]
fluid: {density: 1000.0, kinematic_viscosity: 1.0e-2}
flow: {drive: {kind: pressure_gradient, gradient: 1.0}}
particles:
  defaults: {diameter: 0.01, density: 2650.0, motion: {kind: fixed}}
  spheres:
    - position: [0.0, 0.0, 0.0]
mesh: {cells_per_diameter: 8}
run: {end_time: 0.2, time_step: 0.001}

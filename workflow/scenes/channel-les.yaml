# Turbulent closed channel at Re_tau = u_tau delta / nu = 180, LES (WALE, van Driest filter).
# Validation: U+(y+) and the rms profiles against Moser, Kim & Mansour (1999),
# U_b+ against 15.69 (Lee & Moser 2015); benchmarks/channel_les.py.
# Water, half-height delta = 20 mm: u_tau = 180 nu / delta = 9 mm/s, driving
# gradient u_tau^2 / delta = 4.05e-3 m/s2, eddy-turnover time delta / u_tau = 2.22 s.
# Box 4 delta x 2 delta x 2 delta (720 x 360 x 360 wall units: wide enough for
# the mean and rms profiles at Re_tau 180; the usual 2 pi x pi box costs 2.5 x).
# Grid 32 x 32 x 40: dx+ 22.5, dy+ 11.3, dz+ 1.3 at the walls to 25 at the centre
# (wall-resolved LES; a DNS would need dx+ <= 12, dy+ <= 7).
name: channel-les
description: Turbulent channel at Re_tau 180, LES (WALE); mean and rms profiles vs Moser, Kim & Mansour 1999
domain:
  min: [0.0, 0.0, 0.0]
  max: [0.08, 0.04, 0.04]
  periodic: [true, true, false]
gravity: [0.0, 0.0, 0.0]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-6
boundaries: {zmin: wall, zmax: wall}
flow:
  drive: {kind: friction_velocity, friction_velocity: 0.009}
  initial: {kind: turbulent, amplitude: 1.0, modes: 4, seed: 1}
mesh:
  cells: [32, 32, 40]
  wall_stretching: 20
solver:
  turbulence: les
  les: {model: WALE, delta: vanDriest}
run:
  end_time: 35.6          # 16 delta / u_tau: 8 to develop, 8 to average (benchmarks/channel_les.py)
  adaptive_time_step: true
  cfl: 0.5
  max_courant: 1.5
  write_interval: 4.45    # end_time / 8
  average_from: 17.8      # 8 delta / u_tau: the running means of the second half

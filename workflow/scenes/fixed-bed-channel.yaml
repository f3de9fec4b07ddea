# Turbulent open channel (no-slip bed, free-slip lid, periodic x and y) at Re_tau = u_tau d / nu = 180
# over the study's bed geometry (Ji et al. 2013, REFERENCE.md section 1; docs/bedload.md): spheres
# D = 0.1 d, the bed of ji2013-mini (beds/ji2013-mini.h5: 300 spheres, crest k = 3.05 D, mean surface
# 2.13 D), every sphere held (the prescribed backend without a motion holds them all).
# Units and flow those of ji2013-mini: D = 1 mm, d = 10 mm, u_tau = 0.03232 m/s, nu = 1.7956e-6 m2/s,
# T = d / u_tau = 0.3094 s (the Shields number entrain check prints plays no part: nothing moves).
# Grid: 8 cells per D, uniform from the wall to the lid (mesh.refined_box is the domain): dx+ = dy+ =
# dz+ = 2.25, a DNS (entrain check's "first cell 2.25 > 2" is the smooth wall's rule; the wall here lies
# under the bed). Box 15 D x 7.5 D (1.5 d x 0.75 d, 270 x 135 wall units, 576 000 cells), the mini's, so
# that its fixed-bed numbers and these are of one bed, and so that the run fits 3 hours on the two
# cores here by entrain check's estimate: 5.82 CPU h = 2.91 h on 2 ranks (2 d x 1 d: 5.2 h).
# Measured (a few real steps): 0.45 s of wall and 0.87 CPU s a step on 2 ranks (the estimate: 1.82).
# Schedule, the first step T/2400: a precursor LES (WALE) at 6 cells per D for 3 T, mapped onto the
# DNS; 0.5 T spin-up; 3 T of statistics (run.average_from, the running means); checkpoints every 30 min.
# Results (entrain stats RUN): y_b and k_s of the two-parameter log-law fit with their uncertainties,
# U_b+, the double-averaged profiles and the dispersive stresses, beside Table I (y_b = 0.84 k, the
# reference below; k_s = 0.807 k: properties of the bed geometry more than of Re_tau, docs/bedload.md).
# Its clear-water twin on the same grid: smooth-channel-dns.
name: fixed-bed-channel
description: "Turbulent open channel at Re_tau 180 over the study's bed (D = 0.1 d, crest 3 D, all held), DNS at 8 cells per D; y_b, k_s vs Ji et al. 2013 Table I"
domain:
  min: [0.0, 0.0, 0.0]
  max: [0.015, 0.0075, 0.01]
  periodic: [true, true, false]
gravity: [0.0, 0.0, -9.81]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.7956e-6
boundaries: {zmin: wall, zmax: slip}
flow:
  drive: {kind: friction_velocity, friction_velocity: 0.03232}
  initial: {kind: turbulent, amplitude: 1.0, modes: 4, seed: 1}
particles:
  defaults: {diameter: 0.001, density: 2650.0}
  spheres:
    - bed: {file: beds/ji2013-mini.h5, height: 2.385, friction: 0.4, seed: 1, fixed_below: 1.0, water_working: 0.6, window: 3.0}
mesh:
  cells_per_diameter: 8
  refined_box: {min: [0.0, 0.0, 0.0], max: [0.015, 0.0075, 0.01]}
solver:
  turbulence: laminar
  les: {model: WALE, delta: vanDriest}
run:
  end_time: 1.0829
  adaptive_time_step: true
  time_step: 1.289e-4
  max_time_step: 1.6e-4
  cfl: 0.5
  max_courant: 1.5
  write_interval: 0.077351
  average_from: 0.1547
  checkpoint: {every_wall: 1800}
  precursor: {cells_per_diameter: 6, turbulence: les, end_time: 0.92823}
reference:
  name: Ji et al. (2013) Table I, y_b = 0.84 k
  quantity: bed.y_b
  value: 2.559e-3
  source: "Ji, Munjiza, Avital, Ma & Williams (2013), Phys. Fluids 25, 056601, Table I: y_b = 0.84 k (k: this bed's crest, 3.047 mm)"

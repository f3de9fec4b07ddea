# Laminar bed load, case A1: pressure-driven laminar flow over a thick mobile bed between two no-slip walls,
# the flow rate set (Aussillous et al. 2013, J. Fluid Mech. 736, 594; simulated by Biegert, Vowinckel &
# Meiburg 2017, J. Comput. Phys. 340, 105; REFERENCE.md section 6). Targets: h_f/D 7.05 +- 0.5,
# Shields number 0.24 +- 0.03, q_p/q_f 1.2e-2 (5.0e-3 to 1.9e-2); Biegert: 7.15, 0.224, 6.71e-3.
#
# Numbers. D = 1 mm, s = rho_p/rho_f = 2.1, g = 9.81: Ga = sqrt((s - 1) g D^3)/nu = 0.397 sets
# nu = 2.6166e-4 m2/s (D^2/nu = 3.82 ms, the time unit below). Re_b = q_f/nu = 0.301: the drive
# (meanVelocityForce: its mean counts every cell, solid ones included) holds the mixture's flow rate
# U H = Re_b nu, U = 5.2507e-3 m/s over H = 15 D; q_f = U H - q_p is Re_b less the particles' share,
# about 1 % (benchmarks/bedload_laminar.py measures q_p and reports Re_b on q_f).
# Box: 6 D x 6 D periodic (Biegert 11.3 D x 11.3 D), 15 D high. The bed (beds/bedload-laminar.h5,
# `entrain bed bedload-laminar-a1`, shared with -a2): 36 fixed spheres in a hexagonal layer at random
# heights (each lowest point 0 to 1 D above the wall) and 250 spheres rained onto it at friction 0.15,
# settled: bulk fraction 0.595, the solid fraction below 0.05 from 7.95 D, so h_f = 7.05 D at rest,
# the experiment's (mobilising dilates the bed, by a fraction of D; the measured h_f is the result).
# Contact: linear, contact time 0.2 ms (0.05 D^2/nu, under the particle response time s D^2/(18 nu) =
# 0.12 D^2/nu), DEM step 10 us as derive() sizes it (t_c/20; 159 a fluid step). Friction 0.15 (Biegert's
# kinetic; YADE's Coulomb law has one coefficient, so no static 0.8). Restitution 0.3: no lubrication
# model here, so Biegert's dry 0.97 (which their lubrication force damps) would let grains rebound that
# physically cannot (impact Stokes number s v D/(9 nu) ~ 2e-3, far below the no-rebound limit 10);
# Kidanemariam & Uhlmann (2014), who had no lubrication either, used 0.3 and matched the experiment.
# Time step: CFL 0.1 on 1.5 U (Biegert's CFL): 1.585 ms = 0.41 D^2/nu, viscous number nu dt/h^2 26.5
# at 8 cells per D; the largest cell Courant number then runs at 0.20 (the clear fluid is faster than U).
# Measured, 20-40 steps from the settled bed (docs/bedload.md, "Laminar bed load"): PISO correctors
# 2 diverge at step 2 and 4 (auto's choice at viscous number 13, CFL 0.05) at step 32, the Courant number
# growing at the bottom wall; 6 hold at 13 (40 steps), 5 and 6 at 26.5 (50 and 20 steps), 3 and 6 in the
# mobilisation (viscous number 3.3, 30 steps); a step of 0.86 D^2/nu (viscous number 55) stops at step 3,
# a grain moving a cell a step: the step must stay near the particle response time. Hence 6 correctors,
# set, for every stage.
# Preparation (Biegert's): mobilised at 8 x the flow rate, switched to this one when h_f is 0.15 D below
# its target: two runs, `benchmarks/bedload_laminar.py` (the second from the first's particles.h5 and
# mapped fields). `entrain check`'s Shields line is the turbulent study's estimate (Dean's correlation)
# and does not apply here: the Shields number is (6 Re_b / Ga^2)(D / h_f)^2 = 0.23 at h_f 7.05 D.
name: bedload-laminar-a1
description: Laminar bed load, case A1 of Aussillous et al. (2013) as simulated by Biegert et al. (2017), Re_b 0.301, Ga 0.397, s 2.1; a reduced 6 D box
domain:
  min: [0.0, 0.0, 0.0]
  max: [0.006, 0.006, 0.015]
  periodic: [true, true, false]
gravity: [0.0, 0.0, -9.81]
fluid:
  density: 1000.0
  kinematic_viscosity: 2.6166e-4
boundaries: {zmin: wall, zmax: wall}
flow:
  drive: {kind: bulk_velocity, velocity: 5.2507e-3}
particles:
  defaults: {diameter: 0.001, density: 2100.0, material: grain}
  materials:
    grain: {model: linear, contact_time: 2.0e-4, restitution: 0.3, friction: 0.15}
  spheres:
    - bed: {file: beds/bedload-laminar.h5, count: 250, friction: 0.15, seed: 23, fixed_below: 0.0,
            water_working: null, base: {kind: hexagonal, height_range: 1.0}}
mesh: {cells_per_diameter: 8}
dem: {backend: yade}
solver: {n_correctors: 6}
run:
  end_time: 1.72    # about 450 D^2/nu; benchmarks/bedload_laminar.py runs the stages in parts
  cfl: 0.1

# ten Cate, Nieuwstad, Derksen & Van den Akker (2002), Phys. Fluids 14, 4012,
# case E4 (Re 31.9): a sphere D = 15 mm, rho_p = 1120 kg/m3, released from
# rest with its bottom 120 mm above the floor of a closed 100 x 100 x 160 mm
# box, centred; fluid rho = 960 kg/m3, mu = 0.058 Pa s (nu = mu / rho).
name: tencate-e4
description: ten Cate et al. (2002) case E4, Re 31.9; a 15 mm sphere settling in a closed box, moved by YADE
domain:
  min: [-0.05, -0.05, 0.0]
  max: [0.05, 0.05, 0.16]
gravity: [0.0, 0.0, -9.81]
fluid:
  density: 960
  kinematic_viscosity: 6.04167e-05
particles:
  defaults:
    diameter: 0.015
    density: 1120.0
  materials:
    nylon:
      # A wet landing: impact Stokes numbers below 10 do not rebound
      # (Gondret et al. 2002); ten Cate's sphere stops on the floor. The contact
      # is stretched over several fluid steps (Kempe & Froehlich 2012 practice).
      contact_time: 0.02
      restitution: 0.1
      friction: 0.4
  spheres:
    - position: [0.0, 0.0, 0.1275]
mesh:
  cells_per_diameter: 8
  # Uniform cells in a column 2 D wide down the sphere's path, from the floor
  # to above the release point; graded towards the side walls and the lid.
  refined_box:
    min: [-0.015, -0.015, 0.0]
    max: [0.015, 0.015, 0.145]
dem:
  backend: yade
run:
  end_time: 1.3
  # Released from rest: no velocity for the CFL number; 0.005 s keeps the
  # Courant number near 0.35 at the measured peak speed and 8 cells per diameter.
  time_step: 0.005
reference:
  name: ten Cate et al. (2002) case E4, peak settling speed
  quantity: peak_settling_speed
  value: 0.12224
  source: ten Cate, Nieuwstad, Derksen & Van den Akker (2002), Phys. Fluids 14, 4012
  curve: tenCate2002_velocity_Re32.2_digitized.csv
  # u_z(t) against the measured curve ranks runs (sweeps, compare); the peak
  # speed and its relative error are reported beside it. Compared while the
  # sphere is more than one diameter above the floor: the approach to the
  # floor is lubrication-dominated (not resolved here), and the digitised
  # curve integrates to ~125 mm of travel where the gap is 120 mm, so its
  # landing cannot be matched by a sphere released 120 mm up.
  curve_min_gap: 1.0
  metric: curve_l2_error

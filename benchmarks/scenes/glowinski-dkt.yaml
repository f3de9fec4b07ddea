# Glowinski, Pan, Hesla, Joseph & Periaux (2001), J. Comput. Phys. 169, 363, section 5.3
# (../shared/reference/REFERENCE.md section 5): drafting, kissing and tumbling of two spheres.
# Box 1 x 1 x 4 cm with no-slip walls; D = 0.1667 cm, rho_p = 1.5 g/cm3, rho_f = 1 g/cm3,
# nu = 0.01 cm2/s, g = 981 cm/s2 along -z; released from rest at (0.5, 0.5, 3.5) cm (sphere 0,
# the trailing one) and (0.5, 0.5, 3.16) cm (sphere 1, the leading one). Here in SI.
# Used by benchmarks/glowinski_dkt.py (two resolutions; its docstring gives the cost).
name: glowinski-dkt
description: Glowinski et al. (2001) drafting-kissing-tumbling of two spheres in a closed 1 x 1 x 4 cm box, moved by YADE
domain: {min: [0.0, 0.0, 0.0], max: [0.01, 0.01, 0.04]}
gravity: [0.0, 0.0, -9.81]
fluid: {density: 1000.0, kinematic_viscosity: 1.0e-6}
particles:
  defaults: {diameter: 0.001667, density: 1500.0}
  materials:
    # Glowinski et al. keep the spheres apart by a short-range repulsive force along the line
    # of centres (no friction); here a frictionless linear contact stretched over four fluid
    # steps (Kempe & Froehlich 2012 practice, as tencate-e4), its overlap at most ~ v t_c / pi
    # (0.01-0.05 D at 2-6 cm/s of approach; measured 0.008 D at 8 cells per diameter).
    repulsive: {contact_time: 2.0e-3, restitution: 0.5, friction: 0.0}
  spheres:
    - position: [0.005, 0.005, 0.035]
    - position: [0.005, 0.005, 0.0316]
mesh:
  cells_per_diameter: 8
  # Uniform cells in a column 6 mm wide (3.6 D) down the spheres' path, graded towards the
  # side walls: the spheres fall along the axis until they kiss and tumble, and a centre may
  # move 1 D off the axis before its stencil leaves the column. From the floor to above the
  # release point: by t = 0.25 s the spheres are ~5 mm above the floor (the digitised curves).
  refined_box: {min: [0.002, 0.002, 0.0], max: [0.008, 0.008, 0.0375]}
dem: {backend: yade}
run:
  # Past the kissing (0.155 s; later on coarse meshes), into the tumbling, to the end of the
  # digitised curves (0.25 s), before the spheres reach the floor.
  end_time: 0.25
  # Released from rest: no velocity for the CFL number. 5e-4 s keeps the Courant number
  # at 0.43 at the trailing sphere's peak 0.18 m/s at 8 cells per diameter; the benchmark
  # sets 0.004 s / cells per diameter, the same Courant number at every resolution.
  time_step: 5.0e-4

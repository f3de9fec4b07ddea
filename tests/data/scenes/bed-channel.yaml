name: bed-channel
description: An open channel over a layer of fixed spheres with two free ones on top (YADE), a few steps
domain: {min: [0.0, 0.0, 0.0], max: [0.04, 0.04, 0.04], periodic: [true, true, false]}
gravity: [0.0, 0.0, -9.81]
fluid: {density: 1000.0, kinematic_viscosity: 1.0e-5}
boundaries: {zmin: wall, zmax: slip}
flow:
  drive: {kind: friction_velocity, friction_velocity: 0.01}
particles:
  defaults: {diameter: 0.01, density: 2650.0}
  spheres:
    - {position: [0.005, 0.005, 0.005], fixed: true}
    - {position: [0.015, 0.005, 0.005], fixed: true}
    - {position: [0.025, 0.005, 0.005], fixed: true}
    - {position: [0.035, 0.005, 0.005], fixed: true}
    - {position: [0.005, 0.025, 0.005], fixed: true}
    - {position: [0.015, 0.025, 0.005], fixed: true}
    - {position: [0.025, 0.025, 0.005], fixed: true}
    - {position: [0.035, 0.025, 0.005], fixed: true}
    - {position: [0.01, 0.01, 0.0152]}
    - {position: [0.03, 0.03, 0.0152]}
mesh: {cells_per_diameter: 6}
dem: {backend: yade}
run: {end_time: 0.02, time_step: 0.002, write_interval: 0.004}

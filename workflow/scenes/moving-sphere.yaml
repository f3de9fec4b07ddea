# A sphere pushed at constant speed through fluid at rest in a closed box.
# Re = 0.05 * 0.01 / 1e-5 = 50. Short: half a diameter of travel, 8 steps.
name: moving-sphere
description: Sphere moved at 0.05 m/s along +x through fluid at rest in a closed box (8 steps)
domain:
  min: [-0.03, -0.025, -0.025]
  max: [0.035, 0.025, 0.025]
gravity: [0.0, 0.0, -9.81]
fluid:
  density: 1000.0
  kinematic_viscosity: 1.0e-5
particles:
  defaults:
    diameter: 0.01
    density: 2650.0
    motion:
      kind: constant
      velocity: [0.05, 0.0, 0.0]
  spheres:
    - position: [0.0, 0.0, 0.0]
mesh:
  cells_per_diameter: 8
dem:
  backend: prescribed
run:
  end_time: 0.1            # 0.5 D of travel; CFL 0.5 gives 8 steps of 12.5 ms

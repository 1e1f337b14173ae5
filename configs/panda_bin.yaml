# Franka Panda on a table, reaching down into an open bin (a mesh: scenes/bin.stl, split once into
# convex pieces, cached) while a sphere crosses over it. The bin is a closed surface with a
# 1.5 cm wall; its frame is its centre. It ships with the safety filter on (docs/shapes.md has the
# figures and the commands).
name: panda_bin
description: Franka Panda reaching into an open bin (a non-convex mesh), a sphere crossing over it
robot:
  name: panda
  initial_q: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]           # chosen: a non-singular pose inside the joint limits
  gravity: [0.0, 0.0, -9.81]
ellipsoids:
  method: mvee
task:
  kind: position
  trajectory:
    type: minimum_jerk
    displacement: [0.12, 0.0, -0.2]           # from (0.48, 0, 0.41) down into the bin
    duration: 2.0
obstacles:
  - name: table
    shape: {type: half_space}                 # the solid below z = 0
    pose: {position: [0.0, 0.0, 0.0]}
  - name: bin
    shape: {type: mesh, file: scenes/bin.stl}
    pose: {position: [0.62, 0.0, 0.11]}       # its floor on the table, its rim at z = 0.22
  - name: crossing
    radius: 0.05
    motion: {type: uniform, start: [0.6, 0.6, 0.45], velocity: [0.0, -0.3, 0.0]}
controller:
  measure: collidability
  alpha_avoid: -0.05
  alpha_manipulability: 0.1
  kp: 100.0
  kv: 20.0
  kn: 10.0
  gdot_filter_time: 0.02
  subtask_speed_limit: null
  safety:
    enabled: true
    priority: safety
    clearance_margin: 0.02
    self_collision: true
    joint_limits: true
simulation:
  dt: 0.001
  duration: 5.0
  integrator: rk4
outputs:
  dir: results

# Franka Panda (7 DoF) on a table while a person walks past in front of it, reaching over the
# table: the torso and the head are exact ellipsoids, the forearm a capsule, all moving with the
# person. The hand moves forward and up into where the forearm passes. It ships with the safety
# filter on (docs/shapes.md has the figures and the commands).
name: panda_person
description: Franka Panda on a table, a person (ellipsoid torso and head, capsule forearm) walking past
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
    displacement: [0.1, 0.1, 0.1]             # from (0.48, 0, 0.41) forward, left and up
    duration: 2.0
obstacles:
  - name: table
    shape: {type: half_space}                 # the solid below z = 0
    pose: {position: [0.0, 0.0, 0.0]}
  - name: torso
    shape: {type: ellipsoid, radii: [0.13, 0.22, 0.32]}
    motion: {type: uniform, start: [0.95, 0.8, 0.45], velocity: [0.0, -0.6, 0.0]}
  - name: head
    shape: {type: ellipsoid, radii: [0.09, 0.08, 0.11]}
    motion: {type: uniform, start: [0.95, 0.8, 0.9], velocity: [0.0, -0.6, 0.0]}
  - name: forearm
    shape: {type: capsule, radius: 0.04, length: 0.35}
    motion: {type: uniform, start: [0.7, 0.65, 0.55], velocity: [0.0, -0.6, 0.0], rpy: [0.0, 1.5707963, 0.0]}  # its axis along x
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
  duration: 4.0
  integrator: rk4
outputs:
  dir: results

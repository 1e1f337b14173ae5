# Franka Panda (7 DoF) on a table beside a wall, while a box slides over its upper arm.
# The table top is a half-space at z = 0 (the base stands on it: that pair is the mount, left
# out); the wall is a half-space at y = -0.4 m, the arm's right. The hand moves towards the wall
# and down; a crate slides across the arm at the elbow's height. It ships with the safety filter
# on (docs/shapes.md has the figures and the commands).
name: panda_wall
description: Franka Panda on a table beside a wall, a box sliding across its upper arm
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
    displacement: [0.0, -0.15, -0.15]         # from (0.48, 0, 0.41) towards the wall and down
    duration: 2.0
obstacles:
  - name: table
    shape: {type: half_space}                 # the solid below z = 0
    pose: {position: [0.0, 0.0, 0.0]}
  - name: wall
    shape: {type: half_space, normal: [0.0, 1.0, 0.0]}    # the solid at y < -0.4 m
    pose: {position: [0.0, -0.4, 0.0]}
  - name: crate
    shape: {type: box, size: [0.15, 0.15, 0.15]}
    motion: {type: uniform, start: [0.3, -0.3, 0.72], velocity: [0.0, 0.25, 0.0]}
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

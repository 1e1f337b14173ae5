# Franka Panda (7 DoF) on a table, reaching into the lower compartment of a shelf of boxes while a
# sphere crosses in front of the shelf.
# Every board is a box (size: full edge lengths [m]); the table is a box the base stands on (that
# pair is the mount, left out). It ships with the safety filter on (docs/shapes.md has the
# figures and the commands).
name: panda_shelf
description: Franka Panda on a table reaching into a shelf of boxes, a sphere crossing in front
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
    displacement: [0.22, 0.0, -0.12]          # from (0.48, 0, 0.41) into the compartment
    duration: 2.0
obstacles:
  - name: table
    shape: {type: box, size: [1.6, 1.2, 0.04]}
    pose: {position: [0.3, 0.0, -0.02]}       # its top at z = 0
  - name: shelf_bottom
    shape: {type: box, size: [0.3, 0.6, 0.02]}
    pose: {position: [0.8, 0.0, 0.10]}
  - name: shelf_middle
    shape: {type: box, size: [0.3, 0.6, 0.02]}
    pose: {position: [0.8, 0.0, 0.60]}
  - name: shelf_left
    shape: {type: box, size: [0.3, 0.02, 0.5]}
    pose: {position: [0.8, 0.31, 0.35]}
  - name: shelf_right
    shape: {type: box, size: [0.3, 0.02, 0.5]}
    pose: {position: [0.8, -0.31, 0.35]}
  - name: shelf_back
    shape: {type: box, size: [0.02, 0.64, 0.5]}
    pose: {position: [0.96, 0.0, 0.35]}
  - name: crossing
    radius: 0.05
    motion: {type: uniform, start: [0.5, 0.6, 0.5], velocity: [0.0, -0.3, 0.0]}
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

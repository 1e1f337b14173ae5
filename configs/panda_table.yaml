# Franka Panda (7 DoF) on a table, beside a wall: the hand reaches down to about 5 cm above the
# table top while the two spheres of panda_crossing.yaml cross the arm.
# The table top is a half-space at z = 0 (the base stands on it: that pair is the mount, left
# out); the wall faces the arm at x = 0.75 m. It ships with the safety filter on: the paper's law
# alone (--no-safety) takes a link about 1 cm into the table; with the filter every link keeps the
# clearance margin (docs/shapes.md has the figures and the commands).
name: panda_table
description: Franka Panda (7 DoF) on a table beside a wall, reaching down, two crossing spheres
robot:
  name: panda
  initial_q: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]           # chosen: a non-singular pose inside the joint limits
  gravity: [0.0, 0.0, -9.81]
  # torque limits: the URDF effort limits
ellipsoids:
  method: mvee                # minimum-volume ellipsoids of the collision meshes
task:
  kind: position
  trajectory:
    type: minimum_jerk
    displacement: [0.0, 0.25, -0.36]
    duration: 2.0
obstacles:
  - name: obstacle_a
    radius: 0.06
    motion: {type: uniform, start: [-0.015, 0.3, 0.709], velocity: [0.0, -0.3, 0.0]}
  - name: obstacle_b
    radius: 0.06
    motion: {type: uniform, start: [0.375, -0.45, 0.583], velocity: [0.0, 0.3, 0.0]}
  - name: table
    shape: {type: half_space}                 # the solid below z = 0, its normal +z
    pose: {position: [0.0, 0.0, 0.0]}
  - name: wall
    shape: {type: half_space, normal: [-1.0, 0.0, 0.0]}   # the solid beyond x = 0.75 m
    pose: {position: [0.75, 0.0, 0.0]}
controller:
  measure: collidability
  alpha_avoid: -0.05          # chosen: smaller arms see larger gradients (1/d^2) than the paper's
  alpha_manipulability: 0.1
  kp: 100.0
  kv: 20.0
  kn: 10.0
  gdot_filter_time: 0.02
  subtask_speed_limit: null   # the paper's law; with urdf (g within the URDF velocity limits) this scene collides (docs/reading.md, "Joint speeds")
  # Ours, not the paper's: the torque-level safety filter (docs/safety.md). On here: the paper's
  # law has no row for the table; `--no-safety` runs the law alone.
  safety:
    enabled: true
    priority: safety          # clearance and limits before the task; task: the task first
    clearance_margin: 0.02    # [m] kept between link ellipsoids and obstacle spheres
    self_collision: true      # link-link barriers between non-adjacent links
    joint_limits: true        # URDF position and speed limits
simulation:
  dt: 0.001
  duration: 4.0               # the obstacles have passed by then
  integrator: rk4
outputs:
  dir: results

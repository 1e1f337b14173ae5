# Franka Panda (7 DoF), position task, two crossing spheres
# Moving obstacles cross the arm's path while the end-effector moves; placed from the arm's
# start pose (obstacle_a crosses panda_link4 near t = 1 s, obstacle_b (moving along +y) crosses panda_link6 near t = 1.5 s).
name: panda_crossing
description: Franka Panda (7 DoF), position task, two crossing spheres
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
    displacement: [0.0, 0.25, 0.1]
    duration: 2.0
obstacles:
  - name: obstacle_a
    radius: 0.06
    motion: {type: uniform, start: [-0.015, 0.3, 0.709], velocity: [0.0, -0.3, 0.0]}
  - name: obstacle_b
    radius: 0.06
    motion: {type: uniform, start: [0.375, -0.45, 0.583], velocity: [0.0, 0.3, 0.0]}
controller:
  measure: collidability
  alpha_avoid: -0.05          # chosen: smaller arms see larger gradients (1/d^2) than the paper's
  alpha_manipulability: 0.1
  kp: 100.0
  kv: 20.0
  kn: 10.0
  gdot_filter_time: 0.02
  subtask_speed_limit: null   # the paper's law; with urdf (g within the URDF velocity limits) this scene collides (docs/reading.md, "Joint speeds")
  # Ours, not the paper's: the torque-level safety filter (docs/safety.md). Off here,
  # so this file runs the paper's law; turn it on with enabled: true or `--safety`. With it on,
  # this scene avoids its obstacles with every joint within its URDF speed and position limits.
  safety:
    enabled: false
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

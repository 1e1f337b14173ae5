# UR5 (6 DoF) with a 3-D position task (3 redundant DoF), two crossing spheres
# Moving obstacles cross the arm's path while the end-effector moves; placed from the arm's
# start pose (obstacle_a crosses forearm_link near t = 1 s, obstacle_b (moving along +y) crosses wrist_2_link near t = 1.5 s).
name: ur5_position
description: UR5 (6 DoF) with a 3-D position task (3 redundant DoF), two crossing spheres
robot:
  name: ur5
  initial_q: [0, -1.2, 1.5, -1.9, -1.57, 0]           # chosen: a non-singular pose inside the joint limits
  gravity: [0.0, 0.0, -9.81]
  # torque limits: the URDF effort limits
ellipsoids:
  method: mvee                # minimum-volume ellipsoids of the collision meshes
task:
  kind: position
  trajectory:
    type: minimum_jerk
    displacement: [-0.15, 0.2, 0.1]
    duration: 2.0
obstacles:
  - name: obstacle_a
    radius: 0.06
    motion: {type: uniform, start: [0.154, 0.316, 0.535], velocity: [0.0, -0.3, 0.0]}
  - name: obstacle_b
    radius: 0.06
    motion: {type: uniform, start: [0.529, -0.341, 0.339], velocity: [0.0, 0.3, 0.0]}
controller:
  measure: collidability
  alpha_avoid: -0.05          # chosen: smaller arms see larger gradients (1/d^2) than the paper's
  alpha_manipulability: 0.1
  kp: 100.0
  kv: 20.0
  kn: 10.0
  gdot_filter_time: 0.02
  subtask_speed_limit: null   # the paper's law; alone it collides either way (docs/reading.md, "Joint speeds")
  # Ours, not the paper's: the torque-level safety filter (docs/safety.md). ON here:
  # the paper's law alone collides in this scene (clearance -0.075 m, joints at 5x their rated
  # speed), because its spheres cross the forearm faster than the null space can move it; with the
  # filter the arm avoids them within every URDF limit, the path giving way by up to 4 cm.
  # `--no-safety` (or enabled: false) shows the paper's law alone.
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

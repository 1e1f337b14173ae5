# Study 2's xArm7 crossing base (docs/study/study_xarm7_crossing_rim.yaml) with the look-ahead's
# predictions concurrent: docs/safety.md, "On a robot, better: run the prediction beside the loop".
# UFactory xArm7 (7 DoF), position task, two crossing spheres
# Moving obstacles cross the arm's path while the end-effector moves; placed from the arm's
# start pose (obstacle_a crosses link3 near t = 1 s, obstacle_b (moving along +y) crosses link5 near t = 1.5 s).
name: study_xarm7_crossing_concurrent
description: UFactory xArm7 (7 DoF), position task, two crossing spheres
robot:
  name: xarm7
  initial_q: [0, -0.4, 0, 0.8, 0, 1.2, 0]           # chosen: a non-singular pose inside the joint limits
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
    motion: {type: uniform, start: [-0.114, 0.3, 0.587], velocity: [0.0, -0.3, 0.0]}
  - name: obstacle_b
    radius: 0.06
    motion: {type: uniform, start: [0.282, -0.45, 0.475], velocity: [0.0, 0.3, 0.0]}
controller:
  safety:
    lookahead:
      concurrent: true          # each prediction in a worker process, decided one check period later
  rim_smoothing: 1.0            # the rim blend across the whole cone (the default)
  measure: collidability
  alpha_avoid: -0.05          # chosen: smaller arms see larger gradients (1/d^2) than the paper's
  alpha_manipulability: 0.1
  kp: 100.0
  kv: 20.0
  kn: 10.0
  gdot_filter_time: 0.02
simulation:
  dt: 0.002
  duration: 4.0               # the obstacles have passed by then
  integrator: rk4
outputs:
  dir: results

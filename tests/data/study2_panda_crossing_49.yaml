# Study 2's Panda `crossing` scene 49 (docs/study2.md: seed 2026, base config
# docs/study/study_panda_crossing_rim.yaml), kept here so the tests need no study run: under the
# safety filter alone both measures walk into a trap and collide; the look-ahead avoids it.
name: study_panda_crossing_rim_crossing0049
description: Franka Panda (7 DoF), position task, two crossing spheres
robot:
  name: panda
  urdf: null
  end_effector: null
  locked_joints: null
  initial_q:
  - 0.5885943461163006
  - 0.5545184519744975
  - 0.23631255874712886
  - -1.0590471050120058
  - 0.1977624685662902
  - 1.3447332992607448
  - 0.8602431157727652
  initial_dq: null
  gravity:
  - 0.0
  - 0.0
  - -9.81
  torque_limits: null
ellipsoids:
  method: mvee
  file: null
  overrides: {}
  links: null
task:
  kind: position
  trajectory:
    type: minimum_jerk
    displacement:
    - 0.0035748143687377083
    - 0.23448605249334875
    - 0.010412606410807622
    duration: 2.0
    start: null
  end_rotation_rpy: null
obstacles:
- name: obstacle1
  radius: 0.07304304321779921
  motion:
    type: uniform
    start:
    - 0.3066254136021175
    - 0.6914353109301423
    - 0.3736823431093602
    velocity:
    - 0.1355876982830806
    - -0.0922624699430357
    - 0.06129939592029639
- name: obstacle2
  radius: 0.04233276640226198
  motion:
    type: uniform
    start:
    - 0.002814445640424436
    - 0.05684337677335947
    - 0.6882832123457545
    velocity:
    - -0.003588555119624117
    - 0.037690857152372775
    - -0.133263787030703
controller:
  measure: collidability
  alpha_avoid: -0.05
  alpha_manipulability: 0.1
  kp: 100.0
  kv: 20.0
  kn: 10.0
  phi_max: 1.5707963267948966
  distance_floor: 0.01
  still_speed: 0.01
  rim_smoothing: 1.0
  min_distance_geometry: ellipsoid
  gdot_filter_time: 0.02
  subtask_speed_limit: null
  damping:
    threshold: 0.001
    max_damping: 0.05
  safety:
    enabled: false
    priority: safety
    clearance_margin: 0.02
    self_collision: true
    self_clearance_margin: 0.01
    joint_limits: true
    joint_limit_margin: 0.01
    speed_limit_scale: 0.98
    activation_distance: 0.3
    horizon: 0.5
    self_activation_distance: 0.1
    barrier_gain: 10.0
    joint_limit_gain: 10.0
    slack_weight: 10000.0
    max_pair_rows: 24
    solver: quadprog
simulation:
  dt: 0.002
  duration: 3.0
  integrator: rk4
  engine: pinocchio
outputs:
  dir: results
  plots: false
  playback: false
  playback_fps: 30.0
  playback_geometry: auto

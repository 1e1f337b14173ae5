# Franka Panda (7 DoF) reaching past a pillar seen as a point cloud: scenes/pillar_cloud.npy holds
# 4 000 points sampled on a cylinder mesh (radius 5 cm, height 60 cm; examples/make_pillar_cloud.py
# writes it). The cloud is covered by one sphere per occupied 5 cm voxel (56 spheres; each holds
# its voxel's points), which the measure and the filter read as they read any sphere
# (docs/shapes.md, "Point clouds").
name: panda_cloud
description: Franka Panda (7 DoF) reaching past a pillar given as a point cloud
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
    displacement: [0.0, 0.25, 0.1]
    duration: 2.0
obstacles:
  - name: pillar
    shape: {type: point_cloud, file: scenes/pillar_cloud.npy, voxel: 0.05}
    pose: {position: [0.62, 0.2, 0.3]}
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
  duration: 3.0
  integrator: rk4
outputs:
  dir: results

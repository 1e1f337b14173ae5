# Franka Panda reaching into a shelf whose scene comes from MoveIt: scenes/shelf_scene.yaml is a
# moveit_msgs/PlanningScene (world.collision_objects with primitives and primitive_poses, x y z w
# quaternions). Its table, shelf boards, post (an exact cylinder)
# and ball join the obstacles below (docs/shapes.md, "Importing a MoveIt scene").
name: panda_moveit
description: Franka Panda reaching into a shelf imported from a MoveIt planning scene, a sphere crossing
moveit_scene: scenes/shelf_scene.yaml
robot:
  name: panda
  initial_q: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]
  gravity: [0.0, 0.0, -9.81]
ellipsoids:
  method: mvee
task:
  kind: position
  trajectory:
    type: minimum_jerk
    displacement: [0.22, 0.0, -0.12]
    duration: 2.0
obstacles:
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

# A MoveIt planning scene (moveit_msgs/PlanningScene, as `ros2 topic echo --once /monitored_planning_scene`
# writes it, trimmed to its world): a table, a two-board shelf (one object, two primitives, posed
# relative to the object's pose), a post and a ball. configs/panda_moveit.yaml imports it.
name: shelf_scene
world:
  collision_objects:
    - id: table
      header: {frame_id: world}
      primitives:
        - {type: 1, dimensions: [1.6, 1.2, 0.04]}          # BOX: full edges [m]
      primitive_poses:
        - {position: {x: 0.3, y: 0.0, z: -0.02}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
      operation: 0
    - id: shelf
      header: {frame_id: world}
      pose: {position: {x: 0.8, y: 0.0, z: 0.0}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
      primitives:
        - {type: BOX, dimensions: [0.3, 0.6, 0.02]}
        - {type: BOX, dimensions: [0.3, 0.6, 0.02]}
      primitive_poses:
        - {position: {x: 0.0, y: 0.0, z: 0.10}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
        - {position: {x: 0.0, y: 0.0, z: 0.60}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
    - id: post
      header: {frame_id: world}
      primitives:
        - {type: 3, dimensions: [0.6, 0.02]}               # CYLINDER: height, radius (held by its 32-sided prism)
      primitive_poses:
        - {position: {x: 0.8, y: 0.31, z: 0.35}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
    - id: ball
      header: {frame_id: world}
      primitives:
        - {type: 2, dimensions: [0.05]}                    # SPHERE: radius
      primitive_poses:
        - {position: {x: 0.3, y: -0.45, z: 0.75}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}

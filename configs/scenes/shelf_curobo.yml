# The shelf scene of shelf_scene.yaml as a cuRobo world config (WorldConfig YAML, as cuRobo's
# collision_table.yml): poses are [x, y, z, qw, qx, qy, qz], w first (cuRobo's order). The post is a
# cylinder (exact); a capsule given by base and tip stands beside
# it. A config imports it with `curobo_world: scenes/shelf_curobo.yml` (docs/shapes.md).
cuboid:
  table: {dims: [1.6, 1.2, 0.04], pose: [0.3, 0.0, -0.02, 1.0, 0.0, 0.0, 0.0]}
  shelf_0: {dims: [0.3, 0.6, 0.02], pose: [0.8, 0.0, 0.10, 1.0, 0.0, 0.0, 0.0]}
  shelf_1: {dims: [0.3, 0.6, 0.02], pose: [0.8, 0.0, 0.60, 1.0, 0.0, 0.0, 0.0]}
cylinder:
  post: {radius: 0.02, height: 0.6, pose: [0.8, 0.31, 0.35, 1.0, 0.0, 0.0, 0.0]}
sphere:
  ball: {radius: 0.05, pose: [0.3, -0.45, 0.75, 1.0, 0.0, 0.0, 0.0]}
capsule:
  rail: {radius: 0.015, base: [0.0, 0.0, -0.3], tip: [0.0, 0.0, 0.3], pose: [0.8, -0.31, 0.35, 1.0, 0.0, 0.0, 0.0]}

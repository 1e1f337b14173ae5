# The paper's arm and path with two near misses: obstacles that pass close to the arm without a
# predicted collision. Everything but the obstacles is configs/choi_kim_4link.yaml (see there
# for every choice and its reason). This scene isolates the paper's mechanism: the
# collidability measure ignores obstacles that are not on a collision course, the inverse
# minimum distance reacts to proximity alone. Without avoidance the arm does not collide here.
#
# Given by the paper: 4 links of 1 m and 10 kg, inertia 5/6 kg m^2 (robots/choi_kim_4link.urdf);
# two spherical obstacles in uniform motion; a straight-line path starting and ending at rest
# with bang-bang acceleration xddot_d = [-1, 1, 0] m/s^2; alpha_1 = -0.292 (descend C),
# alpha_2 = 0.1 (ascend H); tau_max = 300 N m per joint.
#
# Everything else the paper leaves out is chosen here, with the reason next to it.
name: choi_kim_4link_near_miss
description: Choi & Kim Section 4 arm and path; two spheres that pass close without a predicted collision.
robot:
  name: choi_kim_4link          # joint 1 yaws about z, joints 2-4 pitch about y (see the URDF header)
  end_effector: end_effector
  # Chosen: an elbow-up pose, far from singular (H = 0.26), end-effector at (1.97, 0, 0.69) m.
  initial_q: [0.0, 0.6, 1.2, 0.9]
  # Chosen: no gravity. The paper gives no gravity direction, and with gravity along -z a
  # stretched arm loads joint 2 with ~440 N m > 300 N m; we state plainly that this scene has
  # no gravity (as if the arm moved in free space), so the torque bound is about dynamics.
  gravity: [0.0, 0.0, 0.0]
  torque_limits: 300.0          # the paper's tau_max (also the URDF effort limits)
ellipsoids:
  method: spheroid              # the paper's Eq. 6: r_a along the link, r_b radial
task:
  kind: position                # m = 3 on n = 4 joints: one degree of redundancy
  trajectory:
    type: bang_bang
    acceleration: [-1.0, 1.0, 0.0]   # the paper's xddot_d
    duration: 2.0               # chosen: 2 s, so the line is [-1, 1, 0] m long (a T^2 / 4)
obstacles:
  # sphere_a passes over links 2-3 while the arm yaws towards it: closest approach 5.1 cm at
  # t = 1.5 s in the no-avoidance run. sphere_b starts 16 cm from the end-effector's link (its
  # closest approach) and moves away along +x.
  - name: sphere_a
    radius: 0.2
    motion: {type: uniform, start: [0.9, 1.3, 2.1], velocity: [-0.1, -0.5, 0.0]}
  - name: sphere_b
    radius: 0.15
    motion: {type: uniform, start: [1.95, 0.35, 0.9], velocity: [0.3, 0.0, 0.0]}
controller:
  measure: collidability
  alpha_avoid: -0.292           # the paper's alpha_1
  alpha_manipulability: 0.1     # the paper's alpha_2
  kp: 100.0                     # chosen: critically damped task error, natural frequency 10 rad/s
  kv: 20.0
  kn: 10.0                      # chosen: null-space velocity error decays at 10 1/s
  phi_max: 1.5707963267948966   # chosen: pi/2; links moving more than 90 deg off the grazing direction contribute 0
  distance_floor: 0.01          # chosen: below 1 cm, 1/d continues as its tangent line (finite)
  still_speed: 0.01             # chosen: below 1 cm/s relative speed, c_ij fades smoothly to 0
  # Ours, not the paper's: Eq. 18 has an unbounded slope at the rim of the collision cone. 1.0
  # blends the collision value into the rim value across the whole cone (exact on its axis and
  # rim, C1 throughout); 0 is Eq. 18 as printed. docs/reproduction.md compares the two.
  rim_smoothing: 1.0
  min_distance_geometry: ellipsoid   # the conventional measure sees the same ellipsoids
  gdot_filter_time: 0.02        # chosen: gdot from a 20 ms low-pass of g, the same for every measure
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
  dt: 0.001                     # chosen: 1 ms, RK4
  duration: 6.0                 # chosen: until both obstacles have left the arm's region
  integrator: rk4
outputs:
  dir: results
  plots: true
  playback: true
  playback_fps: 30

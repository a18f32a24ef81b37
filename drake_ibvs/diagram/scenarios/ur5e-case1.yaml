# UR5e, case 1: a large pose discrepancy for the second arm, in the spirit of the paper's
# Case 1 (Park & Chung 2003, Sec. IV-B, Fig. 7). The task and the cameras are
# drake_ibvs.station constants (models/README.md, "UR5e task" and "UR5e cameras");
# benchmarks/ur5e_task.py measures them (results/ur5e_task.json).
#
# The knot LED (LED 0) moves 333 mm and the gripper turns 69.7 deg (the paper's case 1: 366 mm,
# 71 deg at the PUMA's wrist centre) about an axis 25 deg from its approach axis, which points
# at the cameras at both ends (within 18 deg) and itself turns 28 deg. Along the straight
# screw path between the two tool poses every LED stays >= 28 px inside both images (25.7 px
# at the exploration poses), two LED centres stay >= 14.3 px apart, the elbow and the wrist
# stay bent (|sin q3| >= 0.62, |sin q5| >= 0.55, manipulability >= 0.0164 m^3) and every
# joint >= 0.67 rad inside its limit. Rendered, the five LEDs are found in both images at the
# start, along the path, at the goal and at the twelve exploration poses, each within 0.33 px
# of its projected centre.
#
# Goal image and calibration correspondences as in paper-case1.
#
# The controller, exploration, estimator, planner and simulation sections are paper-case1's,
# unchanged: the visual servo does not change with the arm.
robot: ur5e
name: ur5e-case1
description: "UR5e: 333 mm / 70 deg, the gripper facing two cameras in front of the arm"
# Elbow up, the arm reaching to +x, the gripper's approach axis towards the cameras.
initial_q: [2.7511, -1.6590, 2.4708, -1.3715, 0.5878, 2.7269]
goal_q: [3.9741, -1.6791, 1.9275, -0.3643, 2.1911, 3.3942]
camera_period: 0.1
# 300 x 300 pinhole cameras in front of the arm, on its +y side (= station.cameras.DEFAULT_RIGS
# ["ur5e"]): 0.554 m high, both 1.035 m from (0.397, 0.231, 0.313) m, the centre of the LEDs
# over the straight path and the exploration poses, baseline 0.417 m, vergence 22 deg; fx =
# fy = 620 px. Their directions and the focal length keep every LED >= 25 px inside both
# images at all those poses and put the goal where plain IBVS overshoots out of the image
# (models/README.md, "UR5e cameras"). The left camera is on the -y side.
cameras:
  - name: left
    width: 300
    height: 300
    focal_length_px: 620.0
    xyz: [1.386, 0.419, 0.554]
    rpy: [-1.8578, 0.0, 1.7589]
  - name: right
    width: 300
    height: 300
    focal_length_px: 620.0
    xyz: [1.225, 0.804, 0.554]
    rpy: [-1.8752, 0.0, 2.1582]
jacobian: rls
features:
  source: projected
  noise_px: 3.0
  seed: 0
  respect_image_bounds: true
  round_to_pixels: true
plant:
  # 5 ms: half the cost of 2 ms; the computed-torque servo tracks as well (benchmarks/README.md,
  # "Plant time step"); 10 ms lost two of 20 acceptance runs.
  time_step: 0.005
  servo_natural_frequency: 30.0
  servo_damping_ratio: 1.0
controller:
  # The paper gives neither its gain nor joint-velocity limits; its simulation is the ideal
  # joint-velocity loop of eq. 12. With 3.75 1/s and no limits plain IBVS leaves the image in
  # both cases as in Figs. 7a and 8a, and the planned runs converge in view; of the gains
  # swept, 3.6, 3.75 and 3.9 do both; 3.5 leaves case 2 in view, 4 misses the case-1 planned
  # target on two of five seeds (benchmarks/README.md, "simulation.py").
  # With PUMA-like limits (--gain 2 --max-joint-velocity 1 1 1 2 2 2) plain IBVS stays in view.
  gain: 3.75
  # Near the goal the +-3 px noise, not the gain, sets the final joint error: the gain falls to
  # 2 1/s there (lambda = 2 + 1.75 (1 - exp(-rms / 10 px))); at 3.75 throughout the case-1
  # planned + broyden error was within 0.02 rad on 42 of 60 seeds, with this on 51 of 60, and
  # the direct runs still leave the image (benchmarks/README.md, "simulation.py").
  gain_at_goal: 2.0
  gain_error_scale_px: 10.0
  feedforward: true
  max_joint_velocity: null   # no limits
  damping: 1.0
exploration:
  amplitude_rad: 0.1
  # Not in the paper: when the features fall 25 px RMS behind s*(t) (an estimated J gone
  # wrong), run the moves again and refit J, at most twice, 2 s of servo apart. On random
  # tasks (built on paper-case1) it took the runs that converged in view from 459 to 471 of
  # 500 and those that left the image from 27 to 15 (benchmarks/README.md, "tasks.py").
  reexplore_tracking_error_px: 25.0
  max_reexplorations: 2
  reexplore_interval_s: 2.0
  # Not in the paper, with jacobian: broyden: also when s*(t) has reached the goal and the
  # RMS of s - s* has averaged over 3 px (the convergence tolerance) for 3 s without falling:
  # the arm stopped short along a direction the estimated J has wrong. J is then learnt
  # again as at the start (benchmarks/README.md, "faults.py").
  reexplore_stall_error_px: 3.0
  reexplore_stall_time_s: 3.0
estimator:
  forgetting: 0.95
  initial_covariance: 1.0e+6
  # With U[-3, 3] px noise a secant over |dq| has ~2.5 / |dq| px/rad of noise per entry; the
  # weakest singular value of the stereo Jacobian is 26-40 px/rad here, so short secants wreck
  # J near the goal (benchmarks/README.md, "simulation.py": 1e-4 rad left 0.1 rad joint error).
  min_joint_step: 0.05
  # Rank-1 secant steps do not average the noise; a partial step (0.3) does, over ~3 updates.
  broyden_step: 0.3
  # Broyden from J = 0, as in the paper. The 0.3 steps leave the explored J at 0.51 of the
  # finite differences; at +-3 px that converged in view on more random tasks (187 of 200)
  # than the exact least-squares fit of the exploration (initial_fit: true, 176), whose weak
  # singular values are inflated by the noise (3-4 times the true ones). Without noise, or
  # with rendered features, the fit did better (benchmarks/README.md, "tasks.py").
  initial_fit: false
  # Skip the rows of a point whose innovation |ds - J dq| is over 4 times the median over the
  # points (and over 10 px): one reflection or jump does not bend J. Fault-free paper runs
  # are unchanged by it (benchmarks/README.md, "faults.py").
  innovation_gate: 4.0
planner:
  reference: planned
  views: 6
  method: null          # null = the planner's default estimator ("bundle"); or "full", ...
  knot_index: 0
  exploration_views_as: extra_poses
  max_extra_poses: 6     # the most distinct exploration views fix pi_inf; the others serve F
  peak_feature_speed: 40.0
  min_duration: 5.0
  duration: null        # null = from the image path length and peak_feature_speed
  # Not in the paper: from a fault on (an LED unseen, a stale frame) until the arm has caught
  # up, s*(t) slows while the RMS tracking error of the LEDs seen is over 5 px, to 0.1 of its
  # pace at 12 px: a reference that runs on while the seen LEDs fall behind carries the
  # unseen ones out of the image (benchmarks/README.md, "faults.py").
  pace_tracking_error_px: [5.0, 12.0]
  pace_min_rate: 0.1
  pace_when: faults
simulation:
  duration: 30.0
  convergence_tolerance_px: 3.0
  # Settled means a mean joint speed below 0.005 rad/s over 3 s: the weakest joint direction
  # (wrist, ~36 px/rad) is invisible in the RMS image error (0.02 rad = 0.16 px RMS), and with
  # 0.02 rad/s over 2 s the runs stopped while it was still settling (benchmarks/README.md,
  # "Convergence test").
  convergence_joint_speed: 0.005
  convergence_hold_time: 3.0

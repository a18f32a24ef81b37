# Park & Chung 2003, Sec. IV-B, Case 2 (Fig. 8): same start, another goal. In the paper plain
# IBVS (direct reference) does not converge even with the image bounds ignored; here it leaves
# the image, and with the bounds ignored it converges (`drake-ibvs reproduce` measures both).
#
# Goal image: the pinhole projection of the LED centres at goal_q with the true model (no noise,
# no rounding), computed once at build time; for rendered features the LEDs extracted from the
# images rendered at goal_q. That is the task specification, as in the paper.
# Calibration correspondences for F: the exploration views recorded by the planner (each joint
# out by amplitude_rad and back, one view each), the initial and the goal image — no other scene
# points.
name: paper-case2
description: "Park & Chung 2003 Case 2 (Fig. 8): plain IBVS leaves the image"
robot: puma560
initial_q: [-0.3770, 0.9424, -0.8168, 0.1026, 1.9478, 0.6284]
goal_q: [0.1784, 0.1154, 0.4670, 0.1708, 0.4523, -0.6115]
camera_period: 0.1
# 300 x 300 pinhole cameras (models/README.md, "Cameras"; = station.cameras.DEFAULT_RIGS).
cameras:
  - name: left
    width: 300
    height: 300
    focal_length_px: 700.0
    xyz: [-0.88, -0.18, 1.00]
    rpy: [-1.3164, 0.0, -1.5708]
  - name: right
    width: 300
    height: 300
    focal_length_px: 700.0
    xyz: [-0.75, -0.67, 1.00]
    rpy: [-1.3161, 0.0, -1.0579]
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
  # Case 2's planned runs settle later than case 1's (seeds 0-59, planned + broyden: converged
  # by 16.6-37.3 s, case 1 by 25.1 s); with 30 s two of the 60 were cut off while settling at
  # the goal (benchmarks/README.md, "simulation.py").
  duration: 40.0
  convergence_tolerance_px: 3.0
  # Settled means a mean joint speed below 0.005 rad/s over 3 s: the weakest joint direction
  # (wrist, ~36 px/rad) is invisible in the RMS image error (0.02 rad = 0.16 px RMS), and with
  # 0.02 rad/s over 2 s the runs stopped while it was still settling (benchmarks/README.md,
  # "Convergence test").
  convergence_joint_speed: 0.005
  convergence_hold_time: 3.0

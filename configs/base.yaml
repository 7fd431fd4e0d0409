# Every setting of drakecap, with its unit and meaning. configs/<activity>.yaml overrides
# some of them for one activity; `--config FILE` overrides them from a file of the same
# layout (any subset of the keys). Unknown keys are an error. Why each value: docs/method.md.
dynamics:                     # the tracking simulation (drakecap dynamics)
  knots_per_second: 100       # mesh density of the tracking problem (knots per s)
  filter_hz: 8                # low-pass of the tracked kinematics (Hz)
  max_iterations: 80          # most solver iterations; half of them for solving the problem at once
  padding_s: 0.1              # s simulated on each side of the window where the trial allows, then cut off
  contact_stiffness_factor: 1.0  # multiplies the model's contact sphere stiffness
  weights:
    coordinates: 10000.0      # tracking of the coordinates, per rad^2 per s (1 cm of pelvis translation counts as 1 deg)
    speeds: 10.0              # tracking of the speeds, per (rad/s)^2 per s
    accelerations: 10.0       # tracking of the accelerations, per (rad/s^2)^2 per s
    effort: 0.01              # joint torques, per (Nm)^2 per s (also how the feet share the load)
    com_vertical_acceleration: 0.0    # the centre of mass's vertical acceleration (the total vertical GRF), per (m/s^2)^2 per s
  coordinate_factors:         # multipliers of a coordinate's tracking weights (none: 1)
    mtp_angle_r: 0.01         # the toes are locked in IK and free here
    mtp_angle_l: 0.01
muscles:                      # muscle forces from the joint moments (drakecap muscles)
  min_activation: 0.01        # lowest activation (the model's minimum)
  activation_s: 0.015         # activation time constant of De Groote et al. 2016 (s)
  deactivation_s: 0.06        # deactivation time constant (s)
  reserve_optimal_Nm: 1.0     # reserve torque per unit reserve control, every muscle-actuated coordinate (Nm)
  reserve_flag: 0.05          # flag reserves above this share of the coordinate's peak joint moment
  activation_dynamics: true   # De Groote's rise and fall limits between knots; false: every knot apart (static optimisation)
  passive_forces: false       # the fibres' passive (and damping) forces; off, as OpenSim's StaticOptimization and MocoInverse's LaiUhlrich2022 examples (why: docs/method.md)
  compliant_tendons: []       # muscles (names without the side: soleus, gasmed) whose tendon stretches with its force; the rest rigid
  weights:
    activations: 1.0          # squared activations, summed over the muscles, per s
    reserves: 1.0             # squared reserve controls, per s
refine:                       # the pose refinement (drakecap refine); each term is divided by its first value
  filter_hz: 8                # low-pass of the 2D keypoints (Hz)
  unswap_sides: true          # put back left and right landmarks where BlazePose turned the person round (fit.side_swaps)
  contact_level_gap_m: 0.0    # contacts this much apart in height (m) stand on levels of their own (a box, a step); 0: one floor
  solver: gauss-newton        # gauss-newton or lbfgs (solvers/least_squares.py)
  iterations: 20              # most solver iterations per stage
  stage1:                     # body shape and camera extrinsics, pose held
    reprojection: 1.0         # confidence-weighted pixel error
    height: 1.0               # the body's standing height against the one given
    shape: 0.01               # segment scales away from the template's proportions
    keypoint_shift: 1.0       # keypoints away from their template places on their segments, mean square per (2 cm)^2
  stage2:                     # pose, root translation, camera; shape held
    reprojection: 50.0        # confidence-weighted pixel error
    camera: 10.0              # deviation from the stage-1 camera
    foot_velocity: 1.0        # heel/toe speed weighted by contact probability
    foot_slide: 100.0         # heel/toe spread within each contact bout
    flat_floor: 0.0           # spread of heel/toe heights over the contacts on each level
    ballistic: 0.0            # the centre of mass's acceleration away from gravity's where no foot is on the floor
    foot_roll: 10.0           # a flat foot tilted across its width (fifth metatarsal against big toe)
    smoothness: 10.0          # joint linear speed
    lumbopelvic: 1.0          # lumbar flexion away from 0.18 x the hips' flexion
    pose_prior: 10.0          # hips' flexion and adduction and ankles' rotations away from the fit to the 3D landmarks, the thighs' twist and the lumbar joint's twist and side bend away from neutral, per (7.5 deg)^2

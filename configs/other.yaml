# Settings for the "other" activity. Units in each key's comment; unknown keys are an error.
dynamics:
  knots_per_second: 100        # mesh density of the tracking problem (OpenCap: 100/s gait, 50/s others)
  filter_hz: 8                # low-pass of the tracked kinematics (paper Table S1)
  max_iterations: 80
  padding_s: 0.1              # s simulated on each side of the window, where the trial allows
  weights:
    coordinates: 10000.0      # per rad^2 per s (1 cm of pelvis translation counts as 1 deg)
    speeds: 10.0              # per (rad/s)^2 per s
    accelerations: 10.0       # per (rad/s^2)^2 per s: keeps the centre of mass on the measured path
    effort: 0.01              # per (Nm)^2 per s: also settles how the feet share the load
  coordinate_factors:         # multipliers of the tracking weights; mtp is locked in IK, free here
    mtp_angle_r: 0.01
    mtp_angle_l: 0.01
refine:                       # pose refinement (drakecap refine); each term is divided by its first value
  filter_hz: 8                 # low-pass of the 2D keypoints (paper Table S1)
  solver: gauss-newton        # or lbfgs (solvers/least_squares.py)
  iterations: 20              # most iterations per stage
  stage1:                     # body shape and camera extrinsics, pose held
    reprojection: 1.0         # confidence-weighted pixel error
    height: 1.0               # the body's standing height against the one given
    shape: 0.01               # segment scales away from the template's proportions
  stage2:                     # pose, root translation, camera; shape held
    reprojection: 50.0        # paper Table S1
    camera: 10.0              # deviation from the stage-1 camera (off in OpenCap Monocular's code)
    foot_velocity: 1.0        # heel/toe speed weighted by contact probability (Table S1)
    foot_slide: 100.0         # heel/toe spread within each contact bout (Table S1: contact position)
    flat_floor: 0.0          # spread of heel/toe heights over all contacts (paper: none)
    foot_roll: 10.0           # a flat foot tilted across its width (fifth metatarsal vs big toe): ours
    smoothness: 10.0          # joint linear velocity (Table S1)
    lumbopelvic: 1.0          # lumbar flexion ~ 0.18 x hip flexion: keypoints cannot split pelvis tilt from it
    pose_prior: 10.0          # hips' and ankles' rotations near the fit to the 3D landmarks, per (7.5 deg)^2

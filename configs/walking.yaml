# Settings for the "walking" activity. Units in each key's comment; unknown keys are an error.
dynamics:
  knots_per_second: 100        # mesh density of the tracking problem (OpenCap: 100/s gait, 50/s others)
  filter_hz: 6                # low-pass of the tracked kinematics (paper Table S1)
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

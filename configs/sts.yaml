# Sit-to-stand: what differs from configs/base.yaml (its keys, units and meanings).
dynamics:
  knots_per_second: 50
  filter_hz: 4
  weights:
    effort: 0.1
  coordinate_factors:
    ankle_angle_r: 0.1        # as walking's: the contact sets the feet's angles
    ankle_angle_l: 0.1
    subtalar_angle_r: 0.1
    subtalar_angle_l: 0.1
refine:
  filter_hz: 4
  stage2:
    reprojection: 250.0
    flat_floor: 50.0
    pose_prior: 50.0          # as base.yaml's against the reprojection (5x here): else the 2D twists the hips

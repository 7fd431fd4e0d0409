# Walking: what differs from configs/base.yaml (its keys, units and meanings).
dynamics:
  filter_hz: 6
  max_iterations: 120
  padding_s: 0.3
  weights:
    effort: 0.03
  coordinate_factors:
    pelvis_ty: 3.0            # the pelvis's height carries the centre of mass
    ankle_angle_r: 0.1        # the feet's angles are the kinematics' least sure: the contact sets them
    ankle_angle_l: 0.1
    subtalar_angle_r: 0.1
    subtalar_angle_l: 0.1
refine:
  filter_hz: 6
  stage2:
    flat_floor: 100.0

# Jumps and landings: what differs from configs/base.yaml (its keys, units and meanings).
dynamics:
  max_iterations: 120
  padding_s: 0.1
  contact_stiffness_factor: 3.0   # landings of 3-4 BW sink the feet 1-1.5 cm, not 2-3
  weights:
    effort: 0.1
    com_vertical_acceleration: 1000.0   # the landing's total force follows the body's momentum
refine:
  contact_level_gap_m: 0.1    # a box or a step to jump from is a level of its own
  stage2:
    flat_floor: 10.0
    ballistic: 10.0           # in flight the centre of mass falls with gravity

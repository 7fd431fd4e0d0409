# Squats: what differs from configs/base.yaml (its keys, units and meanings).
dynamics:
  knots_per_second: 50
  filter_hz: 4
  weights:
    effort: 0.1
refine:
  filter_hz: 4
  stage2:
    flat_floor: 10.0

# OpenCap's foot-ground contact for LaiUhlrich2022 (opencap-core's simulations, as the project's
# reference data lists them): 6 smooth Hunt-Crossley spheres per foot, centres in the calcn and toes
# frames (m), the left foot mirroring z; scaling moves them with the foot in x and z.
contact:
  stiffness: 1000000.0
  dissipation: 2.0
  static_friction: 0.8
  dynamic_friction: 0.8
  viscous_friction: 0.5
  transition_velocity: 0.2
  spheres:
  - {name: s1_r, body: calcn_r, p_BS: [0.0019, -0.01, -0.0038], radius: 0.032}
  - {name: s2_r, body: calcn_r, p_BS: [0.1484, -0.01, -0.0287], radius: 0.032}
  - {name: s3_r, body: calcn_r, p_BS: [0.1330, -0.01, 0.0516], radius: 0.032}
  - {name: s4_r, body: calcn_r, p_BS: [0.0662, -0.01, 0.0264], radius: 0.032}
  - {name: s5_r, body: toes_r, p_BS: [0.06, -0.01, -0.0188], radius: 0.032}
  - {name: s6_r, body: toes_r, p_BS: [0.045, -0.01, 0.0619], radius: 0.032}
  - {name: s1_l, body: calcn_l, p_BS: [0.0019, -0.01, 0.0038], radius: 0.032}
  - {name: s2_l, body: calcn_l, p_BS: [0.1484, -0.01, 0.0287], radius: 0.032}
  - {name: s3_l, body: calcn_l, p_BS: [0.1330, -0.01, -0.0516], radius: 0.032}
  - {name: s4_l, body: calcn_l, p_BS: [0.0662, -0.01, -0.0264], radius: 0.032}
  - {name: s5_l, body: toes_l, p_BS: [0.06, -0.01, 0.0188], radius: 0.032}
  - {name: s6_l, body: toes_l, p_BS: [0.045, -0.01, -0.0619], radius: 0.032}

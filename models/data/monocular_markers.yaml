# The markers of OpenCap Monocular's virtual set that LaiUhlrich2022's mocap marker set lacks,
# so that `drakecap ik` can track every marker `drakecap refine` writes. Positions in the body
# frames (m; OpenSim's axes: x forward, y up, z right), placed from the model's own geometry at
# the surface landmarks: T6 and L4 over the spinous processes (on the torso, whose origin is at
# L5/S1 and whose C7 marker sits at y = 0.42), the big toe's tip and the index and little
# finger knuckles (second and fifth metacarpal heads). Weights as the mocap set's anatomical
# markers of the same segments in Setup_IK_Mocap.xml.
markers:
  - {name: T6, body: torso, p_BM: [-0.11, 0.25, 0.0], weight: 5.0}
  - {name: L4, body: torso, p_BM: [-0.085, 0.06, 0.0], weight: 5.0}
  - {name: r_bigtoe, body: toes_r, p_BM: [0.05, 0.0, -0.016], weight: 5.0}
  - {name: L_bigtoe, body: toes_l, p_BM: [0.05, 0.0, 0.016], weight: 5.0}
  - {name: R_index, body: hand_r, p_BM: [0.015, -0.085, -0.01], weight: 1.0}
  - {name: R_pinky, body: hand_r, p_BM: [-0.025, -0.075, 0.02], weight: 1.0}
  - {name: L_index, body: hand_l, p_BM: [0.015, -0.085, 0.01], weight: 1.0}
  - {name: L_pinky, body: hand_l, p_BM: [-0.025, -0.075, -0.02], weight: 1.0}

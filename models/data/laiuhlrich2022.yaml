name: LaiUhlrich2022
height: 1.7
bodies:
- name: pelvis
  mass: 11.777
  p_BBcm: [-0.0707, 0.0, 0.0]
  inertia: [0.1028, 0.0871, 0.0579, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [-0.05035, 0.0015049999999999994, 0.0]
    p_BZ: null
    radius: null
    radii: [0.08035, 0.10999500000000001, 0.10726]
  note: ''
- name: femur_r
  mass: 9.3014
  p_BBcm: [0.0, -0.17, 0.0]
  inertia: [0.1339, 0.0351, 0.1412, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.006408107107123676, -0.41152510798934555, -0.001722374321719294]
    radius: 0.05088901927505125
    radii: null
  note: ''
- name: tibia_r
  mass: 3.7075
  p_BBcm: [0.0, -0.1867, 0.0]
  inertia: [0.0504, 0.0051, 0.0511, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.01, -0.4, 0.0]
    radius: 0.032585100208018504
    radii: null
  note: ''
- name: patella_r
  mass: 0.0862
  p_BBcm: [0.0018, 0.0264, 0.0]
  inertia: [2.87e-06, 1.311e-05, 1.311e-05, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [0.0018, 0.0264, 0.0]
    p_BZ: null
    radius: null
    radii: [0.027403511609612272, 0.027403511609612272, 0.027403511609612272]
  note: ''
- name: talus_r
  mass: 0.1
  p_BBcm: [0.0, 0.0, 0.0]
  inertia: [0.001, 0.001, 0.001, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.04877, -0.04195, 0.00792]
    radius: 0.013296491594096582
    radii: null
  note: ''
- name: calcn_r
  mass: 1.25
  p_BBcm: [0.1, 0.03, 0.0]
  inertia: [0.0014, 0.0039, 0.0041, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [0.1788, -0.002, 0.00108]
    radius: 0.028302840163843226
    radii: null
  note: ''
- name: toes_r
  mass: 0.2166
  p_BBcm: [0.0346, 0.006, -0.0175]
  inertia: [0.0003333333333333333, 0.0006666666666666666, 0.001, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [0.0346, 0.006, -0.0175]
    p_BZ: null
    radius: null
    radii: [0.03725546150824602, 0.03725546150824602, 0.03725546150824602]
  note: 'inertia [0.0001, 0.0002, 0.001] breaks the triangle inequality: the two smaller principal moments
    were multiplied by 3.333'
- name: femur_l
  mass: 9.3014
  p_BBcm: [0.0, -0.17, 0.0]
  inertia: [0.1339, 0.0351, 0.1412, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.005409796275718509, -0.41071443480889375, 0.0017345023148350781]
    radius: 0.05094009143704435
    radii: null
  note: ''
- name: tibia_l
  mass: 3.7075
  p_BBcm: [0.0, -0.1867, 0.0]
  inertia: [0.0504, 0.0051, 0.0511, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.01, -0.4, 0.0]
    radius: 0.032585100208018504
    radii: null
  note: ''
- name: patella_l
  mass: 0.0862
  p_BBcm: [0.0018, 0.0264, 0.0]
  inertia: [2.87e-06, 1.311e-05, 1.311e-05, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [0.0018, 0.0264, 0.0]
    p_BZ: null
    radius: null
    radii: [0.027403511609612272, 0.027403511609612272, 0.027403511609612272]
  note: ''
- name: talus_l
  mass: 0.1
  p_BBcm: [0.0, 0.0, 0.0]
  inertia: [0.001, 0.001, 0.001, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.04877, -0.04195, -0.00792]
    radius: 0.013296491594096582
    radii: null
  note: ''
- name: calcn_l
  mass: 1.25
  p_BBcm: [0.1, 0.03, 0.0]
  inertia: [0.0014, 0.0039, 0.0041, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [0.1788, -0.002, -0.00108]
    radius: 0.028302840163843226
    radii: null
  note: ''
- name: toes_l
  mass: 0.2166
  p_BBcm: [0.0346, 0.006, 0.0175]
  inertia: [0.0003333333333333333, 0.0006666666666666666, 0.001, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [0.0346, 0.006, 0.0175]
    p_BZ: null
    radius: null
    radii: [0.03725546150824602, 0.03725546150824602, 0.03725546150824602]
  note: 'inertia [0.0001, 0.0002, 0.001] breaks the triangle inequality: the two smaller principal moments
    were multiplied by 3.333'
- name: torso
  mass: 26.8266
  p_BBcm: [-0.03, 0.32, 0.0]
  inertia: [1.4745, 0.7555, 1.4314, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [-0.0134225, 0.18575, 0.0]
    p_BZ: null
    radius: null
    radii: [0.046577499999999994, 0.21575, 0.2]
  note: ''
- name: humerus_r
  mass: 2.0325
  p_BBcm: [0.0, -0.164502, 0.0]
  inertia: [0.011946, 0.004121, 0.013409, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [0.013144, -0.286273, -0.009595]
    radius: 0.028500409914837883
    radii: null
  note: ''
- name: ulna_r
  mass: 0.6075
  p_BBcm: [0.0, -0.120525, 0.0]
  inertia: [0.002962, 0.000618, 0.003213, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.006727, -0.013007, 0.026083]
    radius: 0.04824175762019063
    radii: null
  note: ''
- name: radius_r
  mass: 0.6075
  p_BBcm: [0.0, -0.120525, 0.0]
  inertia: [0.002962, 0.000618, 0.003213, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.008797, -0.235841, 0.01361]
    radius: 0.017160437977482228
    radii: null
  note: ''
- name: hand_r
  mass: 0.4575
  p_BBcm: [0.0, -0.068095, 0.0]
  inertia: [0.000892, 0.000547, 0.00134, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [0.0, -0.068095, 0.0]
    p_BZ: null
    radius: null
    radii: [0.047800689709651095, 0.047800689709651095, 0.047800689709651095]
  note: ''
- name: humerus_l
  mass: 2.0325
  p_BBcm: [0.0, -0.164502, 0.0]
  inertia: [0.011946, 0.004121, 0.013409, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [0.013144, -0.286273, 0.009595]
    radius: 0.028500409914837883
    radii: null
  note: ''
- name: ulna_l
  mass: 0.6075
  p_BBcm: [0.0, -0.120525, 0.0]
  inertia: [0.002962, 0.000618, 0.003213, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.006727, -0.013007, -0.026083]
    radius: 0.04824175762019063
    radii: null
  note: ''
- name: radius_l
  mass: 0.6075
  p_BBcm: [0.0, -0.120525, 0.0]
  inertia: [0.002962, 0.000618, 0.003213, 0.0, 0.0, 0.0]
  geometry:
  - kind: capsule
    p_BA: [0.0, 0.0, 0.0]
    p_BZ: [-0.008797, -0.235841, -0.01361]
    radius: 0.017160437977482228
    radii: null
  note: ''
- name: hand_l
  mass: 0.4575
  p_BBcm: [0.0, -0.068095, 0.0]
  inertia: [0.000892, 0.000547, 0.00134, 0.0, 0.0, 0.0]
  geometry:
  - kind: ellipsoid
    p_BA: [0.0, -0.068095, 0.0]
    p_BZ: null
    radius: null
    radii: [0.047800689709651095, 0.047800689709651095, 0.047800689709651095]
  note: ''
joints:
- name: ground_pelvis
  parent: ground
  child: pelvis
  X_PF:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions:
  - kind: prismatic
    axis: [1.0, 0.0, 0.0]
    coordinate: pelvis_tx
  - kind: prismatic
    axis: [0.0, 1.0, 0.0]
    coordinate: pelvis_ty
  - kind: prismatic
    axis: [0.0, 0.0, 1.0]
    coordinate: pelvis_tz
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: pelvis_tilt
  - kind: revolute
    axis: [1.0, 0.0, 0.0]
    coordinate: pelvis_list
  - kind: revolute
    axis: [0.0, 1.0, 0.0]
    coordinate: pelvis_rotation
  note: ''
- name: hip_r
  parent: pelvis
  child: femur_r
  X_PF:
    translation: [-0.056276, -0.07849, 0.07726]
    rpy: [0.0, 0.0, 0.0]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: hip_flexion_r
  - kind: revolute
    axis: [1.0, 0.0, 0.0]
    coordinate: hip_adduction_r
  - kind: revolute
    axis: [0.0, 1.0, 0.0]
    coordinate: hip_rotation_r
  note: ''
- name: walker_knee_r
  parent: femur_r
  child: tibia_r
  X_PF:
    translation: [-0.006408107107123676, -0.41152510798934555, -0.001722374321719294]
    rpy: [-1.6954190940986926, 1.5000262983092951, -1.5708027834666685]
  X_CM:
    translation: [-0.011594779489060384, -0.007227228783544338, -0.000987020773303134]
    rpy: [-0.4954980265838169, 1.3933350385469043, -0.3663709223742625]
  motions:
  - kind: revolute
    axis: [0.9992588555512669, 0.025140433128665388, 0.029149583607239817]
    coordinate: knee_angle_r
  note: 'revolute fitted to OpenSim''s coupled motion of knee_angle_r over [0, 140] deg: child-origin
    error RMS 1.33 mm, max 3.41 mm'
- name: patellofemoral_r
  parent: femur_r
  child: patella_r
  X_PF:
    translation: [0.04431, -0.41875999999999997, 0.0]
    rpy: [0.0, 0.0, 0.00113686]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions: []
  note: 'welded: its coordinates are coupled to another joint''s'
- name: ankle_r
  parent: tibia_r
  child: talus_r
  X_PF:
    translation: [-0.01, -0.4, 0.0]
    rpy: [0.17491235644821168, -0.10684434939349807, 4.150603158392663e-08]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.17491235644821168, -0.10684434939349807, 4.150603158392663e-08]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: ankle_angle_r
  note: ''
- name: subtalar_r
  parent: talus_r
  child: calcn_r
  X_PF:
    translation: [-0.04877, -0.04195, 0.00792]
    rpy: [2.4921492210392246, 1.4183416269257698, -3.141587622234675]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [2.4921492210392246, 1.4183416269257698, -3.141587622234675]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: subtalar_angle_r
  note: ''
- name: mtp_r
  parent: calcn_r
  child: toes_r
  X_PF:
    translation: [0.1788, -0.002, 0.00108]
    rpy: [-3.1415893933950425, -0.619900999997487, -1.8940250841037454e-06]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-3.1415893933950425, -0.619900999997487, -1.8940250841037454e-06]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: mtp_angle_r
  note: ''
- name: hip_l
  parent: pelvis
  child: femur_l
  X_PF:
    translation: [-0.056276, -0.07849, -0.07726]
    rpy: [0.0, 0.0, 0.0]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: hip_flexion_l
  - kind: revolute
    axis: [-1.0, -0.0, -0.0]
    coordinate: hip_adduction_l
  - kind: revolute
    axis: [-0.0, -1.0, -0.0]
    coordinate: hip_rotation_l
  note: ''
- name: walker_knee_l
  parent: femur_l
  child: tibia_l
  X_PF:
    translation: [-0.005409796275718509, -0.41071443480889375, 0.0017345023148350781]
    rpy: [1.6954190940986926, -1.500026298309295, -1.5708027834666685]
  X_CM:
    translation: [-0.011910827169730354, -0.006309061108132446, 0.00111549108261589]
    rpy: [0.49949402243753654, -1.391449481288053, -0.37051164808642684]
  motions:
  - kind: revolute
    axis: [-0.9993087254965604, -0.025342100321958133, 0.027200167236839837]
    coordinate: knee_angle_l
  note: 'revolute fitted to OpenSim''s coupled motion of knee_angle_l over [0, 140] deg: child-origin
    error RMS 1.61 mm, max 4.14 mm'
- name: patellofemoral_l
  parent: femur_l
  child: patella_l
  X_PF:
    translation: [0.04431, -0.41875999999999997, 0.0]
    rpy: [0.0, 0.0, 0.00113686]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions: []
  note: 'welded: its coordinates are coupled to another joint''s'
- name: ankle_l
  parent: tibia_l
  child: talus_l
  X_PF:
    translation: [-0.01, -0.4, 0.0]
    rpy: [-0.17491235644821168, 0.10684434939349807, 4.150603158392663e-08]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-0.17491235644821168, 0.10684434939349807, 4.150603158392663e-08]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: ankle_angle_l
  note: ''
- name: subtalar_l
  parent: talus_l
  child: calcn_l
  X_PF:
    translation: [-0.04877, -0.04195, -0.00792]
    rpy: [-2.4921492210392246, -1.4183416269257698, -3.141587622234675]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-2.4921492210392246, -1.4183416269257698, -3.141587622234675]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: subtalar_angle_l
  note: ''
- name: mtp_l
  parent: calcn_l
  child: toes_l
  X_PF:
    translation: [0.1788, -0.002, -0.00108]
    rpy: [-3.1415893933950425, 0.6199009999974869, 1.8940250841037454e-06]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-3.1415893933950425, 0.6199009999974869, 1.8940250841037454e-06]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: mtp_angle_l
  note: ''
- name: back
  parent: pelvis
  child: torso
  X_PF:
    translation: [-0.1007, 0.0815, 0.0]
    rpy: [0.0, 0.0, 0.0]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: lumbar_extension
  - kind: revolute
    axis: [1.0, 0.0, 0.0]
    coordinate: lumbar_bending
  - kind: revolute
    axis: [0.0, 1.0, 0.0]
    coordinate: lumbar_rotation
  note: ''
- name: acromial_r
  parent: torso
  child: humerus_r
  X_PF:
    translation: [0.003155, 0.3715, 0.17]
    rpy: [0.0, 0.0, 0.0]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: arm_flex_r
  - kind: revolute
    axis: [1.0, 0.0, 0.0]
    coordinate: arm_add_r
  - kind: revolute
    axis: [0.0, 1.0, 0.0]
    coordinate: arm_rot_r
  note: ''
- name: elbow_r
  parent: humerus_r
  child: ulna_r
  X_PF:
    translation: [0.013144, -0.286273, -0.009595]
    rpy: [-0.02227083162888665, 0.22807556029317544, -5.6767305214172614e-09]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-0.02227083162888665, 0.22807556029317544, -5.6767305214172614e-09]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: elbow_flex_r
  note: ''
- name: radioulnar_r
  parent: ulna_r
  child: radius_r
  X_PF:
    translation: [-0.006727, -0.013007, 0.026083]
    rpy: [-1.5143056801737642, 1.5361951823258835, 2.8797660166390848e-05]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-1.5143056801737642, 1.5361951823258835, 2.8797660166390848e-05]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: pro_sup_r
  note: ''
- name: radius_hand_r
  parent: radius_r
  child: hand_r
  X_PF:
    translation: [-0.008797, -0.235841, 0.01361]
    rpy: [2.356194490195718, -1.570791132098422, 2.356194490195718]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [2.356194490195718, -1.570791132098422, 2.356194490195718]
  motions: []
  note: ''
- name: acromial_l
  parent: torso
  child: humerus_l
  X_PF:
    translation: [0.003155, 0.3715, -0.17]
    rpy: [0.0, 0.0, 0.0]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: arm_flex_l
  - kind: revolute
    axis: [-1.0, 0.0, 0.0]
    coordinate: arm_add_l
  - kind: revolute
    axis: [0.0, -1.0, 0.0]
    coordinate: arm_rot_l
  note: ''
- name: elbow_l
  parent: humerus_l
  child: ulna_l
  X_PF:
    translation: [0.013144, -0.286273, 0.009595]
    rpy: [0.02227083162888665, -0.22807556029317544, -5.6767305214172614e-09]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [0.02227083162888665, -0.22807556029317544, -5.6767305214172614e-09]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: elbow_flex_l
  note: ''
- name: radioulnar_l
  parent: ulna_l
  child: radius_l
  X_PF:
    translation: [-0.006727, -0.013007, -0.026083]
    rpy: [1.5143056801737642, -1.5361951823258833, 2.8797660166390848e-05]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [1.5143056801737642, -1.5361951823258833, 2.8797660166390848e-05]
  motions:
  - kind: revolute
    axis: [0.0, 0.0, 1.0]
    coordinate: pro_sup_l
  note: ''
- name: radius_hand_l
  parent: radius_l
  child: hand_l
  X_PF:
    translation: [-0.008797, -0.235841, -0.01361]
    rpy: [-2.356194490195718, -1.570791132098422, -2.356194490195718]
  X_CM:
    translation: [0.0, 0.0, 0.0]
    rpy: [-2.356194490195718, -1.570791132098422, -2.356194490195718]
  motions: []
  note: ''
coordinates:
- name: pelvis_tilt
  kind: rotational
  range: [-1.57079633, 1.57079633]
  default: 0.0
  locked_for_ik: false
- name: pelvis_list
  kind: rotational
  range: [-1.57079633, 1.57079633]
  default: 0.0
  locked_for_ik: false
- name: pelvis_rotation
  kind: rotational
  range: [-100.0, 100.0]
  default: 0.0
  locked_for_ik: false
- name: pelvis_tx
  kind: translational
  range: [-100.0, 100.0]
  default: 0.0
  locked_for_ik: false
- name: pelvis_ty
  kind: translational
  range: [-30.0, 30.0]
  default: 0.929999999097643
  locked_for_ik: false
- name: pelvis_tz
  kind: translational
  range: [-100.0, 100.0]
  default: 0.0
  locked_for_ik: false
- name: hip_flexion_r
  kind: rotational
  range: [-0.52359878, 2.0943951]
  default: 0.0
  locked_for_ik: false
- name: hip_adduction_r
  kind: rotational
  range: [-0.87266463, 0.52359878]
  default: 0.0
  locked_for_ik: false
- name: hip_rotation_r
  kind: rotational
  range: [-0.6981317, 0.6981317]
  default: 0.0
  locked_for_ik: false
- name: knee_angle_r
  kind: rotational
  range: [0.0, 2.44346095279206]
  default: 0.0
  locked_for_ik: false
- name: ankle_angle_r
  kind: rotational
  range: [-0.8726646259971648, 0.8726646259971648]
  default: 0.0
  locked_for_ik: false
- name: subtalar_angle_r
  kind: rotational
  range: [-0.610865238198015, 0.610865238198015]
  default: 0.0
  locked_for_ik: false
- name: mtp_angle_r
  kind: rotational
  range: [-0.7853981633974483, 0.52359878]
  default: 0.0
  locked_for_ik: true
- name: hip_flexion_l
  kind: rotational
  range: [-0.52359878, 2.0943951]
  default: 0.0
  locked_for_ik: false
- name: hip_adduction_l
  kind: rotational
  range: [-0.87266463, 0.52359878]
  default: 0.0
  locked_for_ik: false
- name: hip_rotation_l
  kind: rotational
  range: [-0.6981317, 0.6981317]
  default: 0.0
  locked_for_ik: false
- name: knee_angle_l
  kind: rotational
  range: [0.0, 2.44346095279206]
  default: 0.0
  locked_for_ik: false
- name: ankle_angle_l
  kind: rotational
  range: [-0.8726646259971648, 0.8726646259971648]
  default: 0.0
  locked_for_ik: false
- name: subtalar_angle_l
  kind: rotational
  range: [-0.610865238198015, 0.610865238198015]
  default: 0.0
  locked_for_ik: false
- name: mtp_angle_l
  kind: rotational
  range: [-0.7853981633974483, 0.52359878]
  default: 0.0
  locked_for_ik: true
- name: lumbar_extension
  kind: rotational
  range: [-1.57079633, 1.57079633]
  default: 0.0
  locked_for_ik: false
- name: lumbar_bending
  kind: rotational
  range: [-1.57079633, 1.57079633]
  default: 0.0
  locked_for_ik: false
- name: lumbar_rotation
  kind: rotational
  range: [-1.57079633, 1.57079633]
  default: 0.0
  locked_for_ik: false
- name: arm_flex_r
  kind: rotational
  range: [-10.0, 10.0]
  default: 0.0
  locked_for_ik: false
- name: arm_add_r
  kind: rotational
  range: [-10.0, 10.0]
  default: 0.0
  locked_for_ik: false
- name: arm_rot_r
  kind: rotational
  range: [-10.0, 10.0]
  default: 0.0
  locked_for_ik: false
- name: elbow_flex_r
  kind: rotational
  range: [0.0, 2.618]
  default: 0.0
  locked_for_ik: false
- name: pro_sup_r
  kind: rotational
  range: [0.0, 2.09]
  default: 0.0
  locked_for_ik: false
- name: arm_flex_l
  kind: rotational
  range: [-10.0, 10.0]
  default: 0.0
  locked_for_ik: false
- name: arm_add_l
  kind: rotational
  range: [-10.0, 10.0]
  default: 0.0
  locked_for_ik: false
- name: arm_rot_l
  kind: rotational
  range: [-10.0, 10.0]
  default: 0.0
  locked_for_ik: false
- name: elbow_flex_l
  kind: rotational
  range: [0.0, 2.618]
  default: 0.0
  locked_for_ik: false
- name: pro_sup_l
  kind: rotational
  range: [0.0, 2.09]
  default: 0.0
  locked_for_ik: false
markers:
- name: C7
  body: torso
  p_BM: [-0.08, 0.42, 0.003]
  weight: 5.0
- name: R_Shoulder
  body: torso
  p_BM: [0.0, 0.418, 0.142]
  weight: 5.0
- name: L_Shoulder
  body: torso
  p_BM: [0.0, 0.418, -0.142]
  weight: 5.0
- name: R_Sternum
  body: torso
  p_BM: [0.046, 0.385, 0.025]
  weight: 5.0
- name: L_Sternum
  body: torso
  p_BM: [0.046, 0.385, -0.025]
  weight: 5.0
- name: r.ASIS
  body: pelvis
  p_BM: [0.028, 0.01, 0.128]
  weight: 25.0
- name: L.ASIS
  body: pelvis
  p_BM: [0.028, 0.01, -0.128]
  weight: 25.0
- name: r.PSIS
  body: pelvis
  p_BM: [-0.154, 0.025, 0.05]
  weight: 25.0
- name: L.PSIS
  body: pelvis
  p_BM: [-0.154, 0.025, -0.05]
  weight: 25.0
- name: R_HJC
  body: femur_r
  p_BM: [0.0, 0.0, 0.0]
  weight: 0.0
- name: L_HJC
  body: femur_l
  p_BM: [0.0, 0.0, 0.0]
  weight: 0.0
- name: r_thigh1
  body: femur_r
  p_BM: [0.08, -0.324, 0.0047]
  weight: 4.0
- name: r_thigh2
  body: femur_r
  p_BM: [0.08, -0.324, 0.0047]
  weight: 4.0
- name: r_thigh3
  body: femur_r
  p_BM: [0.08, -0.324, 0.0047]
  weight: 4.0
- name: r_thigh4
  body: femur_r
  p_BM: [0.08, -0.324, 0.0047]
  weight: 4.0
- name: r_thigh5
  body: femur_r
  p_BM: [0.08, -0.324, 0.0047]
  weight: 4.0
- name: r_knee
  body: femur_r
  p_BM: [0.008, -0.404, 0.055]
  weight: 20.0
- name: r_mknee
  body: femur_r
  p_BM: [0.011, -0.401, -0.055]
  weight: 0.0
- name: r_shank_antsup
  body: tibia_r
  p_BM: [0.0104, -0.2322, 0.0748]
  weight: 4.0
- name: r_sh2
  body: tibia_r
  p_BM: [0.0104, -0.2322, 0.0748]
  weight: 4.0
- name: r_sh3
  body: tibia_r
  p_BM: [0.0104, -0.2322, 0.0748]
  weight: 4.0
- name: r_sh4
  body: tibia_r
  p_BM: [0.0104, -0.2322, 0.0748]
  weight: 4.0
- name: r_ankle
  body: tibia_r
  p_BM: [-0.01743173319327977, -0.3850714153324481, 0.047270374401061445]
  weight: 20.0
- name: r_mankle
  body: tibia_r
  p_BM: [0.006, -0.38, -0.038]
  weight: 0.0
- name: r_toe
  body: calcn_r
  p_BM: [0.1804591076076043, 0.017621329392155702, 0.0010045120087288524]
  weight: 7.0
- name: r_5meta
  body: calcn_r
  p_BM: [0.1358637931680138, 0.0011148275506769672, 0.06143212399929416]
  weight: 7.0
- name: r_calc
  body: calcn_r
  p_BM: [-0.0321614990234375, 0.014910792724423175, -0.011169500350952148]
  weight: 7.0
- name: L_thigh1
  body: femur_l
  p_BM: [0.08, -0.324, -0.0047]
  weight: 4.0
- name: L_thigh2
  body: femur_l
  p_BM: [0.08, -0.324, -0.0047]
  weight: 4.0
- name: L_thigh3
  body: femur_l
  p_BM: [0.08, -0.324, -0.0047]
  weight: 4.0
- name: L_thigh4
  body: femur_l
  p_BM: [0.08, -0.324, -0.0047]
  weight: 4.0
- name: L_knee
  body: femur_l
  p_BM: [0.008, -0.404, -0.055]
  weight: 20.0
- name: L_mknee
  body: femur_l
  p_BM: [0.011, -0.401, 0.055]
  weight: 0.0
- name: L_ankle
  body: tibia_l
  p_BM: [-0.017, -0.385, -0.047]
  weight: 20.0
- name: L_shank_antsup
  body: tibia_l
  p_BM: [0.0125, -0.3196, -0.06]
  weight: 4.0
- name: L_sh2
  body: tibia_l
  p_BM: [0.0125, -0.3196, -0.06]
  weight: 4.0
- name: L_sh3
  body: tibia_l
  p_BM: [0.0125, -0.3196, -0.06]
  weight: 4.0
- name: L_mankle
  body: tibia_l
  p_BM: [0.006, -0.38, 0.038]
  weight: 0.0
- name: L_toe
  body: calcn_l
  p_BM: [0.1804591076076043, 0.017621329392155702, -0.0010045120087288524]
  weight: 7.0
- name: L_calc
  body: calcn_l
  p_BM: [-0.03, 0.014595760809620103, 0.01]
  weight: 7.0
- name: L_5meta
  body: calcn_l
  p_BM: [0.1358637931680138, 0.0011148275506769672, -0.06143212399929416]
  weight: 7.0
- name: R_elbow_med
  body: humerus_r
  p_BM: [0.005511307928506113, -0.27815427231522133, -0.04596902594196206]
  weight: 5.0
- name: R_elbow_lat
  body: humerus_r
  p_BM: [0.010465358554327054, -0.27318994802928614, 0.04165469065825132]
  weight: 5.0
- name: R_wrist_radius
  body: radius_r
  p_BM: [-0.029656231217050077, -0.22447834413623854, 0.034627006131129665]
  weight: 5.0
- name: R_wrist_ulna
  body: radius_r
  p_BM: [-0.029803361869166458, -0.22533647324862682, -0.010893526752108699]
  weight: 5.0
- name: L_elbow_med
  body: humerus_l
  p_BM: [0.005511307928506113, -0.27815427231522133, 0.04596902594196206]
  weight: 5.0
- name: L_elbow_lat
  body: humerus_l
  p_BM: [0.010465358554327054, -0.27318994802928614, -0.04165469065825132]
  weight: 5.0
- name: L_wrist_radius
  body: radius_l
  p_BM: [-0.035478299767880854, -0.22658405832447762, -0.035856127838937366]
  weight: 5.0
- name: L_wrist_ulna
  body: radius_l
  p_BM: [-0.04018316362823591, -0.22672428894042967, 0.005623399107407863]
  weight: 5.0
measurements:
- name: foot
  marker_pairs:
  - [r_calc, r_toe]
  - [r_calc, r_5meta]
  - [L_calc, L_toe]
  - [L_calc, L_5meta]
  bodies: [talus_r, calcn_r, toes_r, talus_l, calcn_l, toes_l]
  axes: XYZ
- name: tibia_r
  marker_pairs:
  - [r_knee, r_ankle]
  - [r_mknee, r_mankle]
  bodies: [tibia_r]
  axes: XYZ
- name: femur_r
  marker_pairs:
  - [R_HJC, r_knee]
  bodies: [femur_r, patella_r]
  axes: XYZ
- name: tibia_l
  marker_pairs:
  - [L_knee, L_ankle]
  - [L_mknee, L_mankle]
  bodies: [tibia_l]
  axes: XYZ
- name: femur_l
  marker_pairs:
  - [L_HJC, L_knee]
  bodies: [femur_l, patella_l]
  axes: XYZ
- name: pelvisXY
  marker_pairs:
  - [r.ASIS, r.PSIS]
  - [L.ASIS, L.PSIS]
  bodies: [pelvis]
  axes: XY
- name: pelvisZ
  marker_pairs:
  - [L_HJC, R_HJC]
  bodies: [pelvis]
  axes: Z
- name: torsoXY
  marker_pairs:
  - [R_Shoulder, r.PSIS]
  - [L_Shoulder, L.PSIS]
  - [C7, r.PSIS]
  - [C7, L.PSIS]
  bodies: [torso, scapulaPhantom_r, scapulaPhantom_l]
  axes: XY
- name: torsoZ
  marker_pairs:
  - [R_Shoulder, L_Shoulder]
  bodies: [torso, scapulaPhantom_r, scapulaPhantom_l]
  axes: Z
- name: humerus
  marker_pairs:
  - [R_Shoulder, R_elbow_lat]
  - [R_Shoulder, R_elbow_med]
  - [L_Shoulder, L_elbow_lat]
  - [L_Shoulder, L_elbow_med]
  bodies: [humerus_r, humerus_l]
  axes: XYZ
- name: radius
  marker_pairs:
  - [R_wrist_ulna, R_elbow_lat]
  - [R_wrist_radius, R_elbow_med]
  - [L_wrist_ulna, L_elbow_lat]
  bodies: [ulna_r, radius_r, hand_r, ulna_l, radius_l, hand_l]
  axes: XYZ
static_pose:
  coordinate_targets:
    hip_flexion_r: [0.0, 0.1]
    knee_angle_r: [0.0, 0.1]
    knee_adduction_r: [0.0, 0.1]
    ankle_angle_r: [0.08726646259971647, 0.1]
    hip_flexion_l: [0.0, 0.1]
    knee_angle_l: [0.0, 0.1]
    knee_adduction_l: [0.0, 0.1]
    ankle_angle_l: [0.08726646259971647, 0.1]
    lumbar_extension: [0.0, 0.1]
    lumbar_bending: [0.0, 0.1]
    lumbar_rotation: [0.0, 0.1]
  marker_weights:
    C7: 20.0
    R_Shoulder: 5.0
    L_Shoulder: 5.0
    R_Sternum: 5.0
    L_Sternum: 5.0
    r.ASIS: 10.0
    L.ASIS: 10.0
    r.PSIS: 10.0
    L.PSIS: 10.0
    R_HJC: 20.0
    L_HJC: 20.0
    r_knee: 10.0
    r_mknee: 10.0
    r_ankle: 10.0
    r_mankle: 10.0
    r_toe: 10.0
    r_5meta: 10.0
    r_calc: 10.0
    L_knee: 10.0
    L_mknee: 10.0
    L_ankle: 10.0
    L_mankle: 10.0
    L_toe: 10.0
    L_calc: 10.0
    L_5meta: 10.0
    R_elbow_lat: 1.0
    R_wrist_radius: 5.0
    R_wrist_ulna: 5.0
    L_elbow_lat: 1.0
    L_wrist_radius: 5.0
    L_wrist_ulna: 5.0
scale_factors: {}
source: converted by drakecap from LaiUhlrich2022.osim

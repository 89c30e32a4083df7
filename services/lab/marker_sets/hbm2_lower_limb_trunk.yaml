# The LowerLimb_Trunk_HBM2 set of the gaitalytics treadmill recording: anatomical landmarks
# with medial and lateral epicondyles and malleoli (joint centres are their midpoints).
name: hbm2_lower_limb_trunk
description: Lower limb + trunk (HBM2) — LASIS/RASIS/LPSIS/RPSIS, epicondyles, malleoli, MT2/MT5
match: [lowerlimb_trunk_hbm2, hbm2]
roles:
  left_asis: [LASIS]
  right_asis: [RASIS]
  sacrum: [[LPSIS, RPSIS]]
  left_thigh: [LLTHI]
  right_thigh: [RLTHI]
  left_knee: [LLEK]
  right_knee: [RLEK]
  left_knee_medial: [LMEK]
  right_knee_medial: [RMEK]
  left_tibia: [LLSHA]
  right_tibia: [RLSHA]
  left_ankle: [LLM]
  right_ankle: [RLM]
  left_ankle_medial: [LMM]
  right_ankle_medial: [RMM]
  left_heel: [LHEE]
  right_heel: [RHEE]
  left_toe: [LMT2]
  right_toe: [RMT2]
  left_mt5: [LMT5]
  right_mt5: [RMT5]
  c7: [C7]
  t10: [T10]
  clavicle: [JN]
  sternum: [XIPH]
angles:
  left_pelvis: LPelvisAngles
  right_pelvis: RPelvisAngles
  left_hip: LHipAngles
  right_hip: RHipAngles
  left_knee: LKneeAngles
  right_knee: RKneeAngles
  left_ankle: LAnkleAngles
  right_ankle: RAnkleAngles
moments:
  left_hip: LHipMoment
  right_hip: RHipMoment
  left_knee: LKneeMoment
  right_knee: RKneeMoment
  left_ankle: LAnkleMoment
  right_ankle: RAnkleMoment

# Vicon Plug-in Gait (full body and lower body) and the CGM 1.x / 2.x marker names.
# Each role lists candidate labels, tried in order; a nested list is averaged (all needed).
name: plug_in_gait
description: Vicon Plug-in Gait / Conventional Gait Model (LASI, RASI, SACR or LPSI+RPSI, ...)
match: [plugingait, plug-in gait, cgm, pycgm2]
roles:
  left_asis: [LASI]
  right_asis: [RASI]
  sacrum: [SACR, [LPSI, RPSI]]
  left_thigh: [LTHI]
  right_thigh: [RTHI]
  left_knee: [LKNE]
  right_knee: [RKNE]
  left_tibia: [LTIB]
  right_tibia: [RTIB]
  left_ankle: [LANK]
  right_ankle: [RANK]
  left_heel: [LHEE]
  right_heel: [RHEE]
  left_toe: [LTOE]
  right_toe: [RTOE]
  c7: [C7]
  t10: [T10]
  clavicle: [CLAV]
  sternum: [STRN]
  head_front: [[LFHD, RFHD]]
  head_back: [[LBHD, RBHD]]
  head_left: [[LFHD, LBHD]]
  head_right: [[RFHD, RBHD]]
  left_shoulder: [LSHO]
  right_shoulder: [RSHO]
  left_elbow: [LELB]
  right_elbow: [RELB]
  left_wrist_radial: [LWRA]
  right_wrist_radial: [RWRA]
  left_wrist_ulnar: [LWRB]
  right_wrist_ulnar: [RWRB]
# Joint centres computed by the lab's own model, used when present (CGM2 writes these).
joint_centres:
  left_knee: [LKJC]
  right_knee: [RKJC]
  left_ankle: [LAJC]
  right_ankle: [RAJC]
  left_hip: [LHJC]
  right_hip: [RHJC]
centre_of_mass: [CentreOfMass]
# Subject measurements (C3D PROCESSING parameters, mm).
parameters:
  left_knee_width: LKneeWidth
  right_knee_width: RKneeWidth
  left_ankle_width: LAnkleWidth
  right_ankle_width: RAnkleWidth
  left_shoulder_offset: LShoulderOffset
  right_shoulder_offset: RShoulderOffset
# The lab model's outputs (Plug-in Gait conventions: x flexion, y ab/adduction, z rotation).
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

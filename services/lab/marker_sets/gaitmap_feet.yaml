# Foot markers of the gaitmap example recording (toe, calcaneus, 5th metatarsal head).
name: gaitmap_feet
description: gaitmap foot markers (L_TOE, L_FCC, L_FM5, R_...), feet only
match: [gaitmap]
roles:
  left_toe: [L_TOE]
  right_toe: [R_TOE]
  left_heel: [L_FCC]
  right_heel: [R_FCC]
  left_mt5: [L_FM5]
  right_mt5: [R_FM5]

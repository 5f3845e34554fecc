# A zigzag eastwards with several turn angles (30 to 90 degrees, both ways), at a
# slightly slower default speed. About 85 s.
name: zigzag
description: Five 70 cm legs zigzagging east, turning by 30, 60, 60, 75, 90 and 45 degrees.
start: {x_cm: -200, y_cm: 100, heading_deg: 0}
speed_cm_s: 6
steps:
  - turn: 30
  - forward: 70
  - turn: -60
  - forward: 70
  - turn: 60
  - forward: 70
  - turn: -75
  - forward: 70
  - turn: 90
  - forward: 70
  - turn: -45

# Up the left side of the lab, then a right turn and across. About 55 s.
name: l-shape
description: 2 m north, a right turn, 1.5 m east.
start: {x_cm: -100, y_cm: 0, heading_deg: 90}
steps:
  - forward: 200
  - turn: -90
  - forward: 150

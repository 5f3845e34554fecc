# Drive out, pause, visit two points by coordinates (goto turns towards the point, then
# drives to it), and come back slowly. About 130 s.
name: goto-and-wait
description: Out 50 cm, wait, visit (100, 250) and (-100, 250) cm, return to (0, 100) cm.
start: {x_cm: 0, y_cm: 100, heading_deg: 90}
steps:
  - forward: 50
  - wait: 3
  - goto: {x_cm: 100, y_cm: 250}
  - wait: 2
  - {goto: {x_cm: -100, y_cm: 250}, speed_cm_s: 5}
  - {goto: {x_cm: 0, y_cm: 100}, speed_cm_s: 5}
  - turn: 90

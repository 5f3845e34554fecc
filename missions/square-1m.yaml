# A 1 m square, counter-clockwise, starting at the site origin facing +x (the thesis's
# test path). About 75 s at 7 cm/s.
name: square-1m
description: Four 1 m sides with 90 degree left turns, back to the start.
start: {x_cm: 0, y_cm: 0, heading_deg: 0}
steps:
  - forward: 100
  - turn: 90
  - forward: 100
  - turn: 90
  - forward: 100
  - turn: 90
  - forward: 100
  - turn: 90

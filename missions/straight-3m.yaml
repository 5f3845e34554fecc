# One straight 3 m line across the middle of the lab: shows how well the rover holds a
# line (the thesis drove by yaw alone and drifted). About 45 s.
name: straight-3m
description: 3 m along +x at y = 2 m, between the two base anchors and the far one.
start: {x_cm: -150, y_cm: 200, heading_deg: 0}
steps:
  - forward: 300

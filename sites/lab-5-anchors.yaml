# An 8 x 6 m lab with five anchors: one in each corner, 100 mm off the walls, and one
# high on the middle of the far wall. The heights differ so the layout is not coplanar
# and a 3-D fix is possible; the runner still solves in 2-D with the known heights.
# The boundary keeps 300 mm from the walls and leaves out the workbench in the far
# right corner (x > 2 m, y > 3.2 m).
name: lab-5-anchors
anchors:
  - {id: 101, x_mm: -3900, y_mm: -900, z_mm: 1000}
  - {id: 103, x_mm: 3900, y_mm: -900, z_mm: 1000}
  - {id: 104, x_mm: 3900, y_mm: 4900, z_mm: 1800}
  - {id: 105, x_mm: -3900, y_mm: 4900, z_mm: 1800}
  - {id: 106, x_mm: 0, y_mm: 4900, z_mm: 2400}
rover:
  radio_id: 102
  antenna_height_mm: 250
boundary_mm:
  - [-3700, -700]
  - [3700, -700]
  - [3700, 3200]
  - [2000, 3200]
  - [2000, 4700]
  - [-3700, 4700]

# The thesis's best anchor placement (2.2.1 Theorem 1, used in 4.5.2): a 4.6 m equilateral
# triangle, 2300 * sqrt(3) = 3984 mm high. Must equal rover_tui.nav.site.DEFAULT_SITE
# (tests/nav/test_site.py checks it).
name: default
anchors:
  - {id: 101, x_mm: -2300, y_mm: 0, z_mm: 1000}
  - {id: 103, x_mm: 2300, y_mm: 0, z_mm: 1000}
  - {id: 106, x_mm: 0, y_mm: 3984, z_mm: 1000}
rover:
  radio_id: 102            # the rover's P410, as in the thesis
  antenna_height_mm: 250   # antenna phase centre above the floor
# The 6 x 6 m square the rover may drive in.
boundary_mm: [[-3000, -1000], [3000, -1000], [3000, 5000], [-3000, 5000]]

# A site file with errors, for the site load error snapshot and tests.
name: broken
anchors:
  - {id: 101, x_mm: -2300, y_mm: 0}
  - {id: 103, x_mm: 2300, y_mm: oops}
  - {id: 106, x_mm: 0, y_mm: 3984, z_mm: 1000}
rover: {radio_id: 102}

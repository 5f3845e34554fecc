# Anchor 106 is blocked (someone walks in front of it) from 20 s to 35 s: ranges read
# 30 cm long with 6 cm noise, LED flags say NLOS (0x10). Anchor 101 reads 4 cm long always.
seed: 7
range_bias_mm: {101: 40}
nlos:
  - {anchor: 106, bias_mm: 300, from_s: 20, to_s: 35, sigma_mm: 60}

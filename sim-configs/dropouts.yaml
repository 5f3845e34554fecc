# A noisy radio environment: 15 % of conversations time out, and anchor 103 does not
# answer at all (out of range / switched off).
seed: 3
range_dropout: 0.15
anchors_in_range: [101, 106]

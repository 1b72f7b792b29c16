# Backward falls: fall axis 180 deg, training directions 180 +- 15 deg.
name: backward
min_entropy: -0.5       # Table 1
thesis_steps: 1714400   # section 5.2

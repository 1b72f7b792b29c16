# Forward falls: fall axis 0 deg (+x, the pilot's forward), training directions 0 +- 15 deg.
name: forward
min_entropy: 0.0        # Table 1
thesis_steps: 874400    # section 5.1

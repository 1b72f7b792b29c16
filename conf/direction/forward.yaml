# Forward falls: fall axis 0 deg (+x, the pilot's forward), training directions 0 +- 15 deg.
name: forward

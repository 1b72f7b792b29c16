# Backward falls: fall axis 180 deg, training directions 180 +- 15 deg.
name: backward

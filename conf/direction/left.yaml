# Sideways falls to the pilot's left (not in the thesis; its chapter 7's next step): fall axis
# 90 deg, training directions 90 +- 15 deg. The thesis gives no entropy target or step count for
# them: forward's (Table 1: H_min 0.0; 874,400 steps for preset=thesis), the direction whose
# locked fall is closest.
name: left
min_entropy: 0.0
thesis_steps: 874400

# Sideways falls to the pilot's right (not in the thesis; its chapter 7's next step): fall axis
# 270 deg, training directions 270 +- 15 deg. Entropy target and preset=thesis steps as left's.
name: right
min_entropy: 0.0
thesis_steps: 874400

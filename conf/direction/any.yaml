# One policy for every fall direction (not in the thesis): training directions uniform over the
# full circle, every other range of 4.1.2 unchanged. Its test cases are the four directions' nine
# together (36, named forward_T0 ... right_T_AB). No entropy target in the thesis: forward's
# (Table 1, 0.0); preset=thesis trains backward's longer step count (1,714,400).
name: any
min_entropy: 0.0
thesis_steps: 1714400

# Generalisation sweep (section 4.2, Figures 5.15/5.16): every fall direction in 5-degree steps,
# eight strengths, three arm poses; head impact per fall (JSON, CSV) and polar plots.
name: generalise
control_hz: 1000.0
substeps: 1

# Train one controller with SAC (chapter 3, section 4.1.1); at the end evaluate it on the nine
# test cases at control_hz (1 kHz) and write results.json into the run directory.
name: train
control_hz: 1000.0
substeps: 1

# Run the controller on the nine test cases (or cases=FILE) at the exoskeleton's 1 kHz,
# print a table and write results.json into the run directory.
name: evaluate
control_hz: 1000.0
substeps: 1

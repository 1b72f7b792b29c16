# Input-noise robustness (Appendix A) over noise.draws independent draws of the nine cases.
name: noise
control_hz: 1000.0
substeps: 1

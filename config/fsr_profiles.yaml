# Verification profiles of the `fsr` command (not from the paper), in the layout of
# perturbations.yaml. They live in their own file so that the live node never arms them; `fsr`
# reads this file after the node's profiles file (see docs/fsr.md).
#
# `fsr verify` checks the analytic FSR against optimal control for the paper's simulated
# conditions sim_i, sim_ii, sim_iii (perturbations.yaml) and for these two: more than two
# pulses with a gap between them, and a sampled waveform (linear between its samples).
profiles:
  fsr_three_pulse:
    description: "fsr verification: three unequal sagittal pulses with a 0.1 s gap (-1.5, +1.0, +0.5 m/s²; net velocity 0)"
    sagittal:
      pulses:
        - {start: 0.00, end: 0.20, accel: -1.50}
        - {start: 0.30, end: 0.50, accel: 1.00}
        - {start: 0.50, end: 0.70, accel: 0.50}
  fsr_sinusoid:
    description: "fsr verification: one 1.25 Hz sine cycle of platform acceleration, 1.5 m/s² backward first, sampled every 20 ms"
    sagittal:
      waveform:
        times: [0.00, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20, 0.22, 0.24,
                0.26, 0.28, 0.30, 0.32, 0.34, 0.36, 0.38, 0.40, 0.42, 0.44, 0.46, 0.48, 0.50,
                0.52, 0.54, 0.56, 0.58, 0.60, 0.62, 0.64, 0.66, 0.68, 0.70, 0.72, 0.74, 0.76,
                0.78, 0.80]
        accels: [0.0000, -0.2347, -0.4635, -0.6810, -0.8817, -1.0607, -1.2135, -1.3365, -1.4266,
                 -1.4815, -1.5000, -1.4815, -1.4266, -1.3365, -1.2135, -1.0607, -0.8817, -0.6810,
                 -0.4635, -0.2347, 0.0000, 0.2347, 0.4635, 0.6810, 0.8817, 1.0607, 1.2135,
                 1.3365, 1.4266, 1.4815, 1.5000, 1.4815, 1.4266, 1.3365, 1.2135, 1.0607, 0.8817,
                 0.6810, 0.4635, 0.2347, 0.0000]

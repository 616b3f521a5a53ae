# Perturbation profiles for mos_monitor: the planned platform acceleration of each trial.
#
# Times are in seconds relative to the trial start (the `trial_start` trigger), accelerations in
# m/s² in the platform frame: sagittal positive = forward (anterior), frontal positive = left.
# A pulse is a constant acceleration on [start, end). Pulses may overlap; they add.
#
# The rows below are the paper's Table 3 (Inkol & Vallis 2019) WITH ITS CORRECTION:
# Table 3 prints D0 = Df (a zero-length deceleration pulse) for conditions ii, iii and all four
# experimental rows, while the text (Section 3.1) says the pulses are back to back, interpulse
# delay D0 - Af = 0. So D0 = Af here: the deceleration pulse starts where the acceleration ends.
# (Table 3's Sh-vs-NSh magnitude row also prints p1 in [-1, ..., 3]; with p2 = -p1 it is
# [-1, ..., -3]. That row is a sweep, not a profile, and is not listed.)
#
# Adding a profile: copy a block and rename it. A multi-pulse profile is a longer `pulses` list;
# a sampled profile (e.g. a recorded or sinusoidal waveform) gives `waveform` with `times` (s,
# non-decreasing; two equal times make a jump) and `accels` (m/s²), interpolated linearly and
# zero outside its first and last time. Both may be given on one axis, and both axes may move.
# Example, kept out of the list so that it is not armed by accident:
#
#   sinusoid_left:
#     description: one 1 Hz cycle of 1.5 m/s² to the left, sampled every 10 ms
#     frontal:
#       waveform:
#         times:  [2.00, 2.01, 2.02, ...]
#         accels: [0.000, 0.094, 0.188, ...]
#   double_tap:
#     sagittal:
#       pulses:
#         - {start: 2.0, end: 2.2, accel: -1.0}
#         - {start: 2.2, end: 2.4, accel: 1.0}
#         - {start: 3.0, end: 3.2, accel: -1.0}
#         - {start: 3.2, end: 3.4, accel: 1.0}
#
# Check a file with:  python -m mos_monitor.model.profiles_check config/perturbations.yaml

profiles:
  # --- Experimental (Table 3, after Maki et al. 1996). Onset 2.00 s after the trigger. -------
  small_forward:
    description: "Table 3 experimental, small forward platform translation (D0 = Af corrected)"
    sagittal:
      pulses:
        - {start: 2.00, end: 2.30, accel: 0.73}
        - {start: 2.30, end: 2.60, accel: -0.73}
  small_backward:
    description: "Table 3 experimental, small backward platform translation (D0 = Af corrected)"
    sagittal:
      pulses:
        - {start: 2.00, end: 2.30, accel: -1.00}
        - {start: 2.30, end: 2.60, accel: 1.00}
  large_forward:
    description: "Table 3 experimental, large forward platform translation (D0 = Af corrected)"
    sagittal:
      pulses:
        - {start: 2.00, end: 2.30, accel: 2.20}
        - {start: 2.30, end: 2.60, accel: -2.20}
  large_backward:
    description: "Table 3 experimental, large backward platform translation (D0 = Af corrected)"
    sagittal:
      pulses:
        - {start: 2.00, end: 2.30, accel: -3.00}
        - {start: 2.30, end: 2.60, accel: 3.00}

  # --- Simulated conditions (Table 3, Section 3.1). Onset at the trigger. -------------------
  sim_i:
    description: "Table 3 simulated condition i: -1/+1 m/s², 0.2 s pulses"
    sagittal:
      pulses:
        - {start: 0.00, end: 0.20, accel: -1.00}
        - {start: 0.20, end: 0.40, accel: 1.00}
  sim_ii:
    description: "Table 3 simulated condition ii: -1/+1 m/s², 0.3 s pulses (D0 = Af corrected)"
    sagittal:
      pulses:
        - {start: 0.00, end: 0.30, accel: -1.00}
        - {start: 0.30, end: 0.60, accel: 1.00}
  sim_iii:
    description: "Table 3 simulated condition iii: -2/+2 m/s², 0.3 s pulses (D0 = Af corrected)"
    sagittal:
      pulses:
        - {start: 0.00, end: 0.30, accel: -2.00}
        - {start: 0.30, end: 0.60, accel: 2.00}

  # --- Frontal plane (not in the paper): the large magnitude to the left. -------------------
  large_left:
    description: "frontal-plane platform translation to the left, 2.2 m/s² pulses of 0.3 s"
    frontal:
      pulses:
        - {start: 2.00, end: 2.30, accel: 2.20}
        - {start: 2.30, end: 2.60, accel: -2.20}

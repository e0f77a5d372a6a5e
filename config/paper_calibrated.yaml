# The paper's scenario with the printed surface gain read as a misprint (tools/calibrate_paper.py,
# docs/paper.md). The paper compares its controllers "using the same set of system parameters"
# (section 5.3), so the reading of β applies to all three; then each controller's own gains
# are fitted to its own row of Table 2. Changes from config/paper.yaml are marked CALIBRATED.
description: >-
  Paper section 5, calibrated: shared beta 0.75 for all three controllers (printed 2: it
  bounds IAE above Table 2); ANTSMC sigma 300 (printed 0.1) and d_hat(0) = the printed bounds
  (2, 5, 9) (printed 0), Mobayen K1 0.1, K2 1, p 0.2 (not printed), each fitted to its own
  row of Table 2; plant, disturbance, trajectory, a/b, alpha, delta and RNTSMC's d as printed.
scenario:
  duration_s: 10.0          # the paper's figures span 10 s; IAE/ISE are integrated over all of it
  control_rate_hz: 1000.0
  rk4_substeps: 2
  initial_position_rad: [0.8, 0.9]
  initial_velocity_rad_s: [0.0, 0.0]
  controller: antsmc
arm:                        # nominal model used by the controllers (Table 1)
  dynamics_form: paper      # eq. 44 as printed (misprint 2); 'textbook' is the Lagrangian model
  gravity_m_s2: 9.8
  link1: {mass_kg: 0.4, length_m: 1.0, inertia_kg_m2: 5.0}
  link2: {mass_kg: 1.2, length_m: 0.8, inertia_kg_m2: 5.0}
plant:
  dynamics_form: paper
  mismatch: {mass_scale: 1.1}   # "10 % variance in the nominal values of the joint masses"
  disturbance:                  # tau_d(t) of section 5
    joint1:
      - {amplitude_nm: 0.2, angular_frequency_rad_s: 3.0}
      - {amplitude_nm: 0.02, frequency_hz: 13.0}     # sin(26 pi t)
    joint2:
      - {amplitude_nm: 0.1, angular_frequency_rad_s: 2.0}
      - {amplitude_nm: 0.01, frequency_hz: 13.0}
reference:
  kind: paper               # q_di = A_i - 7/5 e^-t + 7/20 e^-4t, A = (1.25, 1.4)
controllers:
  antsmc:
    a: 7                    # printed "b = 7, a = 5" violates b < a < 2b (misprint 1): a/b = 7/5
    b: 5
    beta: [0.75, 0.75]               # CALIBRATED, shared (printed 2: it floors IAE at 0.66)
    alpha1: 1.0
    alpha2: 0.5
    sigma: [300.0, 300.0, 300.0]     # CALIBRATED (printed 0.1)
    d_hat_initial: [2.0, 5.0, 9.0]   # CALIBRATED (printed 0): start from the printed bounds
    delta: 0.015
  rntsmc:
    a: 7
    b: 5
    beta: [0.75, 0.75]               # CALIBRATED, shared with ANTSMC and Mobayen
    alpha1: 1.0
    alpha2: 0.5
    d: [2.0, 5.0, 9.0]
  mobayen:
    a: 7
    b: 5
    beta: [0.75, 0.75]               # CALIBRATED, shared with ANTSMC and RNTSMC
    # Not printed in the paper. Fitted at the shared beta to the paper's own Mobayen row of
    # Table 2 by tools/calibrate_paper.py (10.2 % mean distance; flat in K1, K1 -> 0 and the
    # smallest p are best), so the comparator performs as the paper reports it (docs/paper.md).
    k1_per_s2: [0.1, 0.1]
    k2: [1.0, 1.0]
    p: 0.2
metrics:
  converge_threshold_rad: 0.01

# The paper's scenario with ANTSMC calibrated toward Table 2 (tools/calibrate_paper.py).
# Everything is as in config/paper.yaml except three ANTSMC gains, marked CALIBRATED below.
description: >-
  Paper section 5, ANTSMC calibrated: beta 0.5 (printed 2), sigma 100 (printed 0.1),
  d_hat(0) = the printed bounds (2, 5, 9) (printed 0); plant, disturbance, trajectory,
  a/b, alpha, delta and the other controllers as printed.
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
    beta: [0.5, 0.5]                 # CALIBRATED (printed 2): the printed beta floors IAE at 0.66
    alpha1: 1.0
    alpha2: 0.5
    sigma: [100.0, 100.0, 100.0]     # CALIBRATED (printed 0.1)
    d_hat_initial: [2.0, 5.0, 9.0]   # CALIBRATED (printed 0): start from the printed bounds
    delta: 0.015
  rntsmc:
    a: 7
    b: 5
    beta: [2.0, 2.0]
    alpha1: 1.0
    alpha2: 0.5
    d: [2.0, 5.0, 9.0]
  mobayen:
    a: 7
    b: 5
    beta: [2.0, 2.0]
    # Not printed in the paper. Fitted to the paper's own Mobayen row of Table 2 by
    # tools/calibrate_paper.py (19 % mean distance, the best the printed surface allows),
    # so the comparator performs as the paper reports it; see docs/paper.md.
    k1_per_s2: [1.0, 1.0]
    k2: [4.0, 4.0]
    p: 0.5
metrics:
  converge_threshold_rad: 0.01

# The paper's scenario of section 5, as printed (read as in the misprint list, docs/paper.md).
description: >-
  Paper section 5 as printed: Table 1 nominal arm, true masses +10 %, tau_d(t), q(0) = (0.8, 0.9),
  the section 5 trajectory and gains, control at 1 kHz with zero-order hold.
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
    beta: [2.0, 2.0]
    alpha1: 1.0
    alpha2: 0.5
    sigma: [0.1, 0.1, 0.1]
    d_hat_initial: [0.0, 0.0, 0.0]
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
    # Not printed in the paper. Fitted at the printed beta to the paper's own Mobayen row of
    # Table 2 by tools/calibrate_paper.py --betas 2 (18.7 % mean distance, the best the printed
    # surface allows), so the comparator performs as the paper reports it; docs/paper.md.
    k1_per_s2: [0.5, 0.5]
    k2: [2.0, 2.0]
    p: 0.3
metrics:
  converge_threshold_rad: 0.01

# A realistic adult upper limb in an exoskeleton (the paper's J = 5 kg·m² and L1 = 1 m are far
# from a human arm). Base for the hardware templates and config/emulated_human_arm.yaml.
#
# Human segments: 80 kg male, Plagenhoef (1983) fractions: upper arm 3.25 % (2.6 kg, COM at
# 43.6 % of 0.30 m), forearm 1.87 % (1.5 kg, COM 43 % of 0.26 m), hand 0.65 % (0.52 kg).
# The model's point masses sit at the link ends,
# so each is the gravity-equivalent mass (first moment / length), plus the exoskeleton links:
#   link1: 2.6 kg × 0.436 = 1.13 kg human + 1.1 kg exo link and elbow motor ≈ 2.2 kg at 0.30 m
#   link2: forearm + hand first moment 0.35 kg·m about the elbow → 1.0 kg at 0.35 m + 0.6 kg exo
# Joint inertias J include the links' own inertia and the reflected rotor inertia.
# Angles follow the paper's Figure 5: q1 from the horizontal (arm hanging down: q1 = −π/2),
# q2 the elbow flexion relative to the upper arm (straight arm: q2 = 0).
description: >-
  Adult upper limb + exoskeleton (80 kg male, Plagenhoef fractions), textbook dynamics, limits
  from the functional range of motion; periodic flexion/extension within it.
scenario:
  duration_s: 12.0
  control_rate_hz: 1000.0
  rk4_substeps: 2
  initial_position_rad: [-1.40, 0.60]      # shoulder flexion ≈ 10°, elbow 34°
  initial_velocity_rad_s: [0.0, 0.0]
  controller: antsmc
arm:
  dynamics_form: textbook
  gravity_m_s2: 9.81
  link1: {mass_kg: 2.2, length_m: 0.30, inertia_kg_m2: 0.12}
  link2: {mass_kg: 1.6, length_m: 0.35, inertia_kg_m2: 0.06}
plant:
  dynamics_form: textbook
  mismatch: {mass_scale: 1.10}             # the wearer differs from the nominal model by 10 %
  friction:
    coulomb_nm: [0.3, 0.2]
    viscous_nm_s_per_rad: [0.2, 0.1]
  disturbance:
    joint1: [{amplitude_nm: 0.3, angular_frequency_rad_s: 3.0}]
    joint2: [{amplitude_nm: 0.15, angular_frequency_rad_s: 2.0}]
reference:
  kind: periodic
  periodic:
    lower_rad: [-1.40, 0.60]               # shoulder flexion 10°–55°, elbow 34°–92°
    upper_rad: [-0.60, 1.60]
    period_s: 6.0
controllers:
  antsmc:
    a: 7
    b: 5
    beta: [0.3, 0.3]
    alpha1: 1.0
    alpha2: 0.5
    sigma: [5.0, 5.0, 5.0]
    d_hat_initial: [1.0, 1.0, 0.5]
    delta: 0.02
    d_hat_max: 30.0                        # a long-running daemon: bounded adaptation
    leakage_per_s: 0.01
    live:                                  # `exohil ctl set KEY VALUE` (docs/daemon.md)
      - {key: beta, low: 0.1, high: 1.0}
      - {key: sigma, low: 0.5, high: 50.0}
      - {key: alpha2, low: 0.1, high: 1.0}
      - {key: delta, low: 0.005, high: 0.1}
  rntsmc: {a: 7, b: 5, beta: [0.3, 0.3], alpha1: 1.0, alpha2: 0.5, d: [2.0, 2.0, 1.0]}
  mobayen: {a: 7, b: 5, beta: [0.3, 0.3], k1_per_s2: [4.0, 4.0], k2: [4.0, 4.0], p: 0.5}
  ctc: {kp_per_s2: [100.0, 100.0], kd_per_s: [20.0, 20.0]}
  # Transparency (scenario.controller: transparent): gravity + friction compensation with the
  # plant's friction model (eq. 3) and values (plant.friction above; measure them on a real
  # rig), 80 % of the friction so the arm never moves on by itself.
  transparent:
    coulomb_nm: [0.3, 0.2]
    viscous_nm_s_per_rad: [0.2, 0.1]
    coulomb_smoothing_rad_s: 0.05
    friction_scale: 0.8
    live:
      - {key: friction_scale, low: 0.0, high: 1.0}
  # Assist-as-needed (scenario.controller: assist): transparency, plus ANTSMC's torque toward
  # the reference where the wearer is more than 0.05 rad (2.9°) off, fully from 0.1 rad on,
  # scaled by the level (exohil ctl set level 0.5).
  assist:
    level: 1.0
    deadband_rad: 0.05
    ramp_rad: 0.05
    live:
      - {key: level, low: 0.0, high: 1.0}
      - {key: deadband_rad, low: 0.0, high: 0.3}
safety:
  joints:
    # shoulder: ADL flexion 121° / extension 46° (Namdari 2012) → q1 = θ − 90°
    - position_hard_rad: [-2.37, 0.54]
      position_soft_rad: [-2.25, 0.40]
      soft_stiffness_nm_per_rad: 40.0
      velocity_max_rad_s: 2.0              # conservative rehab limit (no ADL source: justify per user)
      torque_max_nm: 25.0
      torque_slew_nm_per_s: 2000.0
    # elbow: anatomical 0–150°, functional 30–130° (Morrey 1981), contemporary 23–142°
    - position_hard_rad: [0.10, 2.50]
      position_soft_rad: [0.30, 2.30]
      soft_stiffness_nm_per_rad: 20.0
      velocity_max_rad_s: 2.0
      torque_max_nm: 12.0
      torque_slew_nm_per_s: 1000.0
  d_hat_max: 30.0
  surface_max: 2.0
  # Stuck encoder (docs/safety.md): a reading frozen while the nominal model, ± b per joint,
  # says the joint must have moved more than d. b = min(B, b0 + ε·|M⁻¹τ| + |M⁻¹|·T): the
  # constant B from 60 s lockstep of every controller (tools/model_residual.py,
  # emulated_human_arm.yaml: |q̈_true − q̈_model| peaks at 3.69 rad/s², shoulder, RNTSMC, and
  # 5.62, elbow, gravity compensation: friction, the 10 % mass mismatch and the disturbance
  # through the light arm's M⁻¹), capping a structured allowance that is small while the
  # torque is: ε = 0.15 (a mass mismatch acts through the torque, δ/(1 + δ)·M⁻¹τ; the emulated
  # plant's 10 % gives 0.091), T = Coulomb friction + disturbance amplitude per joint (the
  # emulated plant's 0.3 + 0.3 and 0.2 + 0.15 N·m: measure them on a real rig), b0 = 1 rad/s²
  # margin (20 s per controller on both human configs: no excess at all beyond the
  # structured terms without b0). It narrows b where the torque on the bus is small (the
  # elbow near q2 = 1.6 rad: about 4 rad/s² instead of 8) and catches a controller pushing a
  # frozen elbow by 1.5 N·m (docs/safety.md, "Slow freezes"). A joint whose reading froze at
  # v0 is caught once v0² > 2·(b − a)·d (a: the controller's push), so with a wide b d is
  # what catches a slow freeze: d = 1 mrad, 2.6 LSB of the AK presets' 16-bit position over
  # ±12.5 rad (0.38 mrad); the check's closest approach in normal running is 0.72 mrad (60 s
  # per controller; the 1 h soak: 0.7). With 2 mrad, a freeze at 0.1 rad/s as the reference
  # starts was caught only by the error-growth rule, after 75-77 ticks.
  # The error-growth rule stays as a second line: |q − q_d| grown 10 mrad with the reading
  # frozen; normal running grows |e| by up to 5.9 mrad while a reading repeats (30 s, CTC;
  # stick-slip of a 100x too soft CTC: 5.1), so 5 mrad would trip a joint that is really still.
  model_acceleration_error_rad_s2: [5.0, 8.0]
  model_mass_error: 0.15
  model_torque_error_nm: [0.6, 0.35]
  model_acceleration_margin_rad_s2: [1.0, 1.0]
  stuck_stop_distance_rad: 0.001
  stuck_error_growth_rad: 0.01
  # Tracking lost: |q_d − q| above 0.1 rad (5.7°) for more than 0.5 s while armed. Normal
  # running (config/emulated_human_arm.yaml, 10 s lockstep) peaks at 0.015 rad: ~7x margin.
  tracking_error_rad: 0.1
  tracking_error_s: 0.5
  # Feedback plausibility (docs/safety.md): the position must move as the reported velocity
  # integrates, within 0.01 rad beyond 0.02 rad/s·T (half the AK presets' 24.4 mrad/s velocity
  # LSB: a still MIT joint reads +12.2 mrad/s); 10 s lockstep (emulated_human_arm.yaml): |Δq − ∫v dt| peaks at 0.4 mrad.
  # While armed the reported torque must follow the command within 2 N·m (20 ms at most
  # outside: a drive out of motor mode reports ~0 N·m). After a stuck, jumping or implausible
  # encoder, or a drive not applying torque, a reset needs 0.5 s of plausible feedback.
  feedback_mismatch_rad: 0.01
  feedback_velocity_tolerance_rad_s: 0.02
  torque_mismatch_nm: 2.0
  torque_mismatch_s: 0.02
  feedback_healthy_s: 0.5
  fault_damping_nm_s_per_rad: 1.0
  # Safe stop (docs/safety.md): the wearer's arm has no holding brake, so zero torque + damping
  # lets it fall past its hard limits. After a fault whose feedback is trusted (estop, tracking
  # lost, velocity limit, controller NaN...) hold the last trusted pose with gravity
  # compensation until an operator reset (hold_s: null). After faults of the feedback, drives
  # or bus (stuck, jumping or stale encoder, drive fault, bus errors...) support: the joint in
  # doubt gets an open-loop constant torque plus the drive's damping
  # (fault_damping_nm_s_per_rad), no position feedback; a joint the fault does not name is held.
  # The constant torque is the gravity torque of the last trusted pose only where that is a
  # stable equilibrium: every link the joint moves at least 0.05 rad below the horizontal over
  # the pose ± 0.1 rad (the hidden-motion target), with an equilibrium for masses ±15 % off the
  # nominal (the emulated wearer is 10 % heavier) that even the lightest arm, undamped, cannot
  # swing out of (else the torque is lowered until it cannot). Elsewhere, e.g. a forearm above
  # the horizontal, it is capped below what the lightest arm needs anywhere in that band: the
  # forearm descends instead of being pushed over the top into the flexion end (plain gravity
  # support did that: 5.2-6.9 rad past the 2.5 rad limit, campaign watched 3 s). The descent is
  # bounded only by damping: after a stuck encoder the drive's Kd acts on a frozen (zero)
  # velocity, and the swing below the horizontal passes the elbow's extension limit; no
  # constant torque without the elbow's position prevents that (docs/safety.md, "Why support is
  # safe"). `untrusted: damp` is no better there (the same swing at up to 9.2 rad/s against
  # 4.9) and worse everywhere else: it drops arms that support keeps below the horizontal.
  # Kp/Kd: a stiff but well-damped hold of the nominal inertias (J 0.12, 0.06).
  safe_stop:
    trusted: hold
    untrusted: support
    hold_kp_nm_per_rad: [40.0, 20.0]
    hold_kd_nm_s_per_rad: [4.0, 2.0]
    hold_s: null
    hold_ramp_s: 1.0
    support_hidden_rad: [0.1, 0.1]
    support_mass_mismatch: 0.15
    support_margin_rad: 0.05
metrics:
  converge_threshold_rad: 0.01

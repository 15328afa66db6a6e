# Tracking (§4.1, cost 26) on a Universal Robots UR5, all 6 joints, simulated from its
# URDF (example-robot-data) with Pinocchio. Every joint goes out from the home pose and back, a
# raised cosine: time-symmetric about L/2, at rest at home at t = 0 and L. The numbers and why:
# docs/robots.md. `ham-rc simulate config/ur5_tracking.yaml --out DIR`.
/**:
  ros__parameters:
    mode: tracking
    period_s: 4.0              # L
    rate_hz: 1000.0
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint,
                  wrist_1_joint, wrist_2_joint, wrist_3_joint]      # the URDF's, chain order
    home_position: [0.0, -1.2, 1.2, -1.57, -1.57, 0.0]             # q_home [rad], at rest
    reference:
      kind: raised_cosine      # y_d = q_home + A ½(1 − cos 2πt/L) per joint
      amplitude: [0.5, -0.4, 0.5, 0.5, 0.5, 0.6]                   # A [rad]
plant:
  ros__parameters:
    model: urdf
    robot: ur5
    kp: [80.0, 80.0, 80.0, 16.0, 16.0, 16.0]          # K_P |A| within 50 % of the effort limits
    kd: [23.82, 31.59, 16.5, 3.93, 4.03, 1.05]        # 2 √(K_P M_jj(q_home)): critical at home
    friction: [0.1]            # D [N m s/rad] on every joint (the UR5 URDF gives none)
    # |ū| ≤ 50 % of the URDF's effort limits (150, 150, 150, 28, 28, 28 N m); the position
    # watchdog uses the URDF's joint limits, max_position |q − q_home| ≤ 3 rad.
    input_limit: [75.0, 75.0, 75.0, 14.0, 14.0, 14.0]
supervisor:
  ros__parameters:
    # Learning beyond the paper (docs/learning.md; why here: docs/robots.md): ÷1000 in 7
    # periods instead of 13 with the paper's law, and a lower final cost and Δt.
    perturbation: bounded      # ε per update so that max|ε R(y − y_d)_j| ≤ amplitude_j
    perturbation_amplitude: [5.0, 5.0, 5.0, 1.0, 1.0, 1.0]   # N m: 7 % of the |ū| budget
    step_size: measured        # base → perturbed → trial → base at the measured line minimum
    direction: conjugate       # PR+ directions over the accepted line steps
    gain: 3200.0               # first trial step K = 0.5 K_P² on the big joints (the learner
                               # weights the wrists); later: the last measured step
    epsilon: 10.0              # not used by a bounded perturbation (only if ∂Γ/∂y ≡ 0)
    error_bound: 0.005         # b of eq. (8) on ‖(q − q_home, q̇)‖
    max_periods: 60
    stop_rule: paper           # freeze on the first base-cost increase (eq. 10)
    min_improvement: 0.05      # ... or once a step lowers the cost by less than 5 %
    freeze_replay: best        # replay the last accepted input
learner:
  ros__parameters:
    gain_weights: [1.0, 1.0, 1.0, 0.04, 0.04, 0.04]   # K_j = K w_j = 0.5 K_P,j²

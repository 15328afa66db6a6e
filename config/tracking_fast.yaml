# The recommended tracking setup (§4.1 task and cost (26), learning beyond the paper; see
# docs/learning.md): bounded perturbations, a measured line search per step, conjugate directions.
# `ham-rc simulate config/tracking_fast.yaml --out DIR`; config/tracking.yaml keeps the paper's law.
/**:
  ros__parameters:
    mode: tracking
    period_s: 4.0              # L
    rate_hz: 1000.0
    joint_names: [joint1, joint2]
    reference:
      theta2_start_fraction: 0.375   # θ2_d bump from 3L/8 to 5L/8 (our C¹ symmetric reading)
      theta2_amplitude: 1.0          # peak of θ2_d at L/2 [rad]
plant:
  ros__parameters:
    kp: [100.0, 100.0]         # the PD pre-feedback of config/tracking.yaml
    kd: [45.0, 17.0]
    initial_position: [0.0, 0.0]
    # input_limit, max_position, max_velocity: the plant's defaults (500 N m, 3 rad, 20 rad/s)
supervisor:
  ros__parameters:
    perturbation: bounded      # ε per update so that max|ε R(y − y_d)| = amplitude
    perturbation_amplitude: [5.0]   # N m, both joints
    step_size: measured        # base → perturbed → trial → base at the measured line minimum
    direction: conjugate       # PR+ directions over the accepted line steps
    gain: 5000.0               # the first trial step (K ≈ 0.5 / σ_max(G)²); later: the last t*·α
    epsilon: 1.0               # not used by a bounded perturbation (only if ∂Γ/∂y ≡ 0)
    error_bound: 0.02          # b of eq. (8) on ‖(q, q̇)‖
    max_periods: 60
    stop_rule: paper           # freeze on the first base-cost increase or trial without descent
    min_improvement: 0.05      # ... or once a step lowers the cost by less than 5 %
    freeze_replay: best        # replay the best input, not the one that did not improve

# The recommended §4.2 setup: the task and cost (28) of config/optimal.yaml, learned with bounded
# perturbations, a measured line search per step and conjugate directions (docs/learning.md).
# The plant keeps its DEFAULT saturation and watchdog limits (500 N m, 3 rad, 20 rad/s): with
# perturbations of at most 5 N m no period comes near them. config/optimal.yaml keeps the paper.
/**:
  ros__parameters:
    mode: optimal
    period_s: 4.0
    rate_hz: 1000.0
    joint_names: [joint1, joint2]
    optimal:
      k_d: 1000.0              # via-pose weight
      k_t: 500.0               # time-symmetry weight
      k_u: 0.001               # input weight
      delta_s: 0.25            # half-width δ of each window of F(t) [s]
      via_times_s: [0.0, 2.0, 4.0]
      via_poses: [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]
plant:
  ros__parameters:
    kp: [100.0, 100.0]
    kd: [45.0, 17.0]
    initial_position: [0.0, 0.0]
supervisor:
  ros__parameters:
    perturbation: bounded
    perturbation_amplitude: [5.0]   # N m, both joints: the ε = 1 perturbations reach 1000 N m
    step_size: measured
    direction: conjugate
    gain: 5.0                  # the first trial step; later: the last measured t*·α
    epsilon: 1.0               # not used by a bounded perturbation (only if ∂Γ/∂y ≡ 0)
    error_bound: 0.01
    max_periods: 100
    stop_rule: paper
    min_improvement: 0.0       # learn to the end: every step still pays here
    freeze_replay: best

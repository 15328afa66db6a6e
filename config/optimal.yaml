# §4.2 of the paper: optimal trajectory generation, cost (28) and the law of §4.2.
# Start and end at the origin, intermediate pose (1.0, 1.0) rad at L/2.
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
    # With ε = 1 the perturbed periods of §4.2 are violent: |ū| up to 1000 N m, the arm swings
    # to 6.2 rad and 37 rad/s. Saturation and watchdog limits are set above that, so the paper's
    # law runs unclipped; on a real arm use a smaller epsilon instead.
    input_limit: [1500.0, 1500.0]
    max_position: 8.0
    max_velocity: 50.0
supervisor:
  ros__parameters:
    gain: 5.0
    epsilon: 1.0
    error_bound: 0.01
    max_periods: 100
    stop_rule: paper
    freeze_replay: stopped

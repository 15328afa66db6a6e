# §4.1 of the paper: tracking of a time-symmetric periodic reference, cost (26), law (27).
# A ROS 2 parameter file: `ros2 run ham_rc_plant plant --ros-args --params-file config/tracking.yaml`
# and the offline twin `ham-rc simulate config/tracking.yaml --out DIR` read the same values.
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
    kp: [100.0, 100.0]         # K_P: closed-loop DC gain 1/100 rad per N m on both joints
    kd: [45.0, 17.0]           # K_D: damping ratio about 1 on each joint at θ2 = 0
    initial_position: [0.0, 0.0]
supervisor:
  ros__parameters:
    gain: 5000.0               # K ≈ 0.5 / σ_max(G)², σ_max ≈ 1/K_P
    epsilon: 1.0               # ε = 1: the paper's law exactly
    error_bound: 0.02          # b of eq. (8) on ‖(q, q̇)‖
    max_periods: 60
    stop_rule: paper           # freeze on the first base-cost increase (eq. 10)
    freeze_replay: stopped     # replay ū(i_stp), as printed

# A Khepera IV ranging its target with DW1000-class UWB (10 Hz, the bias and noise of bag 02's
# fit: `circumnav fit-sensor`, docs/sensing.md), commands over WiFi (50 ms). A wider annulus
# (r_o - r_i = 1.5 m) and a slower robot than config/khepera_iv.yaml, so that 3 sigma of
# noise fit inside the barriers; range_offset calibrates the UWB bias (measure yours with
# `circumnav fit-sensor`). `make demo DEMO_ARGS="--config config/uwb.yaml"`.
controller:
  ros__parameters:
    linear_speed: 0.2
    desired_radius: 1.5
    safe_radius: 0.8
    sensing_radius: 2.3
    k1: 4.0                 # more damping of beta (10 cm sigma: docs/sensing.md)
    k2: 0.7                 # a softer barrier turn on noisy ranges
    kappa: 2.5              # z follows y slowly: a NLOS range kicks beta less (docs/sensing.md)
    design_function: linear
    design_power: 3
    law: range_only
    z_init: steady
    initial_z: 0.0
    z_clock: adaptive
    barrier_margin: 0.005
    saturation: scale
    wheel_base: 0.1054      # the robot's hardware: the simulators take it from here
    max_wheel_speed: 0.814
    max_turn_rate: 1.0      # a kicked turn, held through lost ranges, is half as large
    step_guard: 0.3
    range_timeout: 0.5
    damping_boost: 120.0
    damping_boost_limit: 3000.0
    damping_boost_filter: 0.5
    max_target_speed: 0.0  # a static target: the paper's law
    radial_gain: 10.0      # used only when max_target_speed > 0
    spacing_gain: 1.5       # fleet only (neighbour topics): the speed factor's gain, 1/rad
    min_speed_factor: 0.5
    max_speed_factor: 1.5
    spacing_timeout: 1.0
    clearance: 0.3
    overtake_gap: 0.26      # rad: a robot waits rather than overtake the one ahead
    spacing_wait_band: 0.0  # moving target: near the circle a robot may wait below the floor (0: off)
    inter_range_noise_std: 0.0  # m, the inter-robot range noise the spacing is sized for (0: raw)
    make_way_offset: 0.0     # m, with peers: past a robot that left, this much further out (0: off)
    make_way_hop: false      # with peers: make way by a radial hop from the circle (false: the law's path)
    make_way_speed: 0.07     # m/s, making way: a slower law leaves the circle in a shorter arc
    start_probe_radius: 0.0  # m, a loop and a turn to the circling direction before the law (0: off)
    range_offset: 0.253     # m, subtracted from every range: the UWB bias (bag 02's fit)
    range_noise_std: 0.062  # m, the range noise the design is sized for (the fit)
    max_delay: 0.05         # s, the delay from a range to its command taking effect
sim_robot:
  ros__parameters:
    initial_x: 1.9
    initial_y: 0.2
    initial_yaw: 1.5707963267948966  # 90 deg
    target_x: 0.0
    target_y: 0.0
    sensor_profile: uwb    # 10 Hz, bias 0.253 m, sigma 0.062 m, 5 % outliers and lost, 50 ms
    limit_wheels: true
    seed: 0

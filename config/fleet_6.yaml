# Six Khepera IV robots on one circle, spaced by speed from ranges alone (the fleet
# simulation of `circumnav sim`; docs/design.md, section 6). Each robot runs the single
# robot's controller (the experiment's gains, the paper's radii); `fleet_sim` draws the starts.
controller:
  ros__parameters:
    linear_speed: 0.5
    desired_radius: 0.75
    safe_radius: 0.5
    sensing_radius: 1.4
    k1: 3.0
    k2: 1.0
    kappa: 4.0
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
    max_turn_rate: 2.0
    step_guard: 0.3
    range_timeout: 0.5
    damping_boost: 120.0
    damping_boost_limit: 3000.0
    damping_boost_filter: 0.5
    max_target_speed: 0.0
    radial_gain: 10.0
    spacing_gain: 1.5
    min_speed_factor: 0.5
    max_speed_factor: 1.5
    spacing_timeout: 1.0
    clearance: 0.3
    overtake_gap: 0.26      # rad: a robot waits rather than overtake the one ahead
    spacing_wait_band: 0.0  # moving target: near the circle a robot may wait below the floor (0: off)
    inter_range_noise_std: 0.0  # m, the inter-robot range noise the spacing is sized for (0: raw)
    make_way_offset: 0.3     # m, with peers: past a robot that left, this much further out (0: off)
    make_way_hop: false      # with peers: make way by a radial hop from the circle (false: the law's path)
    make_way_speed: 0.07     # m/s, making way: a slower law leaves the circle in a shorter arc
    start_probe_radius: 0.0  # m, a loop and a turn to the circling direction before the law (0: off)
    range_offset: 0.0       # m, subtracted from every range (a UWB bias's calibration)
    range_noise_std: 0.0    # m, the range noise the design is sized for (0: exact)
    max_delay: 0.0          # s, the delay from a range to its command taking effect
sim_robot:
  ros__parameters:
    target_x: 0.0
    target_y: 0.0
    range_rate_hz: 100.0
    noise_std: 0.001
    dropout: 0.0
    latency: 0.0
    limit_wheels: true
    seed: 0
fleet_sim:
  ros__parameters:
    robots: 6
    fleet_seed: 0
    start_margin: 0.05
    min_start_distance: 0.3
    start_heading_spread: 0.7853981633974483
    inter_noise_std: 0.001
    inter_dropout: 0.1

"""
``make demo``: sim_robot and controller as separate processes over DDS, recorded to MCAP.

A params file with a ``fleet_sim`` section runs a fleet instead: fleet_sim and one
namespaced controller per robot (``fleet_run``); otherwise one robot (``single_run``).

The simulated robot owns time (/clock) and steps in lockstep with the controller, one DDS
round trip per range sample: the machine's speed changes the wall time, not the run. The
demo runs the params file at 100 Hz by default (6,001 round trips for the paper's 60 s);
``--rate 1000`` is ``config/paper_sim.yaml``'s own rate, the paper-exact run. It records
range, cmd_vel, wheel_speeds, odom, target_pose and /diagnostics to the bag
``OUT/<config>``, reads it back for a summary and the four-panel PNG ``OUT/<config>.png``
(with the target's recorded path when it moves), and prints the simulated time reached
about once a second.

It fails (one line on stderr, exit 1) when a node process exits early, or when no new range
is recorded for ``--stall-timeout`` wall seconds: a deadline on progress, never on the
length of the run. Existing outputs are refused unless ``--force``. Outputs are written
beside their final paths and moved there only when the run finished (``bags.outputs``);
SIGINT or SIGTERM stops the nodes (the simulator first), removes the partial recording and
exits 130 or 143. Exit status 0: the barrier held, the range converged (a moving target:
not required) and the run reached its duration.
"""

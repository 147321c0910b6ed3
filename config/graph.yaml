# Node-specific parameters of the ROS graph (the scenario itself is config/paper.yaml).
# Every node of a pair reads both files: `--params-file config/paper.yaml --params-file
# config/graph.yaml`; each node declares only its own names (docs/graph.md has the tables,
# generated from the specs in uwoc_ros/nodes/common.py and these values).
# Everything sits under `/**` on purpose: rcl applies params-file sections in the order they
# were first seen, so a `/**/channel:` section here would override a later command-line
# `-p command_timeout_s:=...` (which lands in `/**`). A user file may still use `/**/name:`.
/**:
  ros__parameters:
    # all nodes
    mode: lockstep                # lockstep | realtime (graph runner: --mode)
    start_time_s: 1.0             # t_0 of sample 0 in lockstep sim time
    heartbeat_period_s: 0.25      # steady-clock timer of every node
    ack_timeout_s: 5.0            # on exit: wait for subscribers to acknowledge everything
    executor: events              # single | events (rclpy.experimental.EventsExecutor)
    expected_nodes: [transmitter, channel, estimator, controller, recorder]
    start_timeout_s: 30.0         # wait for the expected matches before going on
    deferred_publish_s: 0.005     # truth and the */step figures go out this late
    cpu_affinity: ''              # CPUs of the node's process ('1', '0,2-3'); '' = unchanged
    robot: ''                     # frame_id prefix + hardware_id ('' = <ns>/receiver, or
                                  # <ns>/transmitter for the transmitter)
    diagnostics_period_s: 1.0     # /diagnostics updates (steady clock, also in lockstep)
    autostart: true               # configure + activate at start (the graph runner: false)
    nice: 5                       # transmitter, recorder (off the loop): niceness added
    # transmitter
    motion:
      kind: none                  # none | step | ramp | sine (core/world/motion.py)
      start_step: 0
      amplitude_rad: 0.0
      rate_rad_per_step: 0.0
      period_steps: 100.0
    # channel
    command_timeout_s: 2.0        # lockstep deadline for command k (wall clock)
    exit_when_done: true
    start_not_before_unix_s: 0.0  # wall-clock start of step 0 (0: when the graph is ready)
    missing_command:              # a step whose command did not arrive (deadline miss)
      hold_steps: 3               # repeat the last command this many times in a row, then
      policy: brake               # hold | zero | brake (u = -clip(x3, +-u_max), true state)
    actuator:
      hard_limit: 5.0             # [rad/step²] |u| beyond: never applied (>= controller.u_max)
    channel_checkpoint_path: ''   # '' -> $ROS_HOME/uwoc/checkpoints/<ns>/channel.json; off
    channel_checkpoint_max_age_s: 60.0  # [s] a restarted channel continues a run this recent
    fault:                        # fault injection (tests, docs/reliability.md); 0 steps: off
      vd_nan_start_step: 0        # first sample whose Vd is NaN
      vd_nan_steps: 0             # number of NaN samples [step]
      fade_start_step: 0          # first sample of a signal fade
      fade_steps: 0               # fade length [step] (10 = 1 s at Δ = 0.1 s)
      fade_gain: 1.0              # factor on Vd inside the fade [-]
    # estimator
    validation:                   # photodiode plausibility (core/safety.py)
      vd_min_v: -10.0             # [V] Vd = x1 cos(x2 + ψ) + v is signed, ≥ −x1 ≈ −5 V: below
                                  # -10 V it is negative beyond amplitude + noise (σ_v 0.03 V)
      vd_max_v: 100.0             # [V] above: absurd (x1 = 5 V in the paper)
      psi_tolerance_rad: 1.0e-9   # [rad] ψ must be the scan sequence's for that stamp
    checkpoint_path: ''           # '' -> $ROS_HOME/uwoc/checkpoints/<ns>/estimator.json;
                                  # off -> a restart starts from the prior
    checkpoint_max_gap_steps: 200 # [step] a restart older than this starts from the prior
    restart_rate_variance: 1.0    # [(rad/step)²] mid-run restart without checkpoint: x̂3 = 0
    # controller
    controller_checkpoint_path: ''        # the controller's memory, for a restart ('' = off)
    controller_checkpoint_max_gap_steps: 100
    stale_estimate_timeout_s: 1.5 # [s] steady clock; < command_timeout_s (lockstep)
    covariance_gate:              # estimates not acted on (after the first trusted one)
      max_rate_variance: 10.0     # [(rad/step)²] P33 above (P0 = 1000; converged < 1)
      max_bearing_variance: 100.0 # [rad²] P22 above (converged < 5)
    # recorder
    robots: ''                    # /diagnostics kept by hardware_id ('' = the pair's two)
    bag_dir: ''                   # '' -> $ROS_HOME/bags/<namespace>_<date>
    discovery_period_s: 0.1
    chunk_size: 4096              # bytes; small chunks survive SIGKILL
    flush_interval_s: 0.2         # SIGKILL: at most ~0.25 s lost (issue 12: <= 0.5 s)
    namespaces: ['.']             # recorded namespaces, matched exactly; '.' = the pair's own

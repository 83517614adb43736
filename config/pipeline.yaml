# The record → train → deploy loop of a closed-loop axis, one section per node:
#   ros2 launch pgnn_ffw_ros pipeline_launch.py
#   ros2 run pgnn_ffw_ros <node> --ros-args --params-file config/pipeline.yaml
# Out of the box: reference_node plays an excitation through the closed-loop plant while
# recorder_node records joint_states; trainer_node trains J_P on the recording and announces
# the model; feedforward_node loads it; reference_node then sends test moves through it.
# Every option is listed with its default unless a comment says why it differs here.
# Relative paths are relative to the directory the nodes run in.

feedforward_node:
  ros__parameters:
    model_path: ""                  # none yet: the trainer announces one on model_updated
    joint_names: [""]               # or one model per joint, with model_paths
    model_paths: [""]
    unmodelled_joints: [""]         # joints answered with effort 0: the rest of a controller's group
    project_network_output: "auto"  # Π₂(r) on the network output as the model recommends: auto | true | false
    stream_rate_hz: 0.0             # > 0: also play setpoints on 'commands'
    stream_busy_wait: false         # spin between ticks: no wake-up latency, one core while streaming
    stream_thread_priority: 40      # SCHED_FIFO for the sleeping stream thread (needs rtprio; refused: a WARN),
                                    # below controller_manager's 50; 0: normal scheduling
    max_samples: 2000000
    model_directory: "."            # model_updated may name files only under here (the trainer writes here)
    late_after_sec: 0.5
    use_codec: true
    resample_waypoints: false       # true: a planner's waypoints are sampled at the model's rate on JTC's spline
    compute_threads: 1              # > 1: the network on a long reference in that many threads (same setpoints)
    # Any topic's QoS can be overridden the ROS way (both ends of a topic must agree), e.g.:
    # qos_overrides./commands.publisher.reliability: best_effort

plant_node:
  ros__parameters:
    mass: 5.0                       # the paper's plant (eq. 23)
    viscous_damping: 1.0
    stribeck_damping: 20.0
    stribeck_alpha: 20.0
    stiffness: 0.0
    cogging_amplitude: 0.0
    cogging_period: 0.01
    gravity: 0.0                    # > 0: a rotary joint (positions in rad): G sin(y + φ), G = m g l [N m]
    gravity_angle: 0.0              # φ: the joint hangs at rest at -φ
    # A PD at about 5 Hz on the 5 kg mass: kp = m ω², kd = 2·0.7·m·ω, ω = 2π·5 (core/control.py: pd_gains).
    kp: 4934.802200544679
    ki: 0.0
    kd: 219.9114857512855
    effort_limit: 0.0               # 0: no saturation
    encoder_resolution: 1.0e-6      # a 1 µm encoder (the recording must be low-passed, see trainer_node)
    position_noise_std: 0.0
    effort_noise_std: 0.0
    noise_seed: 0
    sample_rate: 1000.0
    realtime_factor: 1.0            # a recorder expects a machine's timing
    publish_joint_states: true
    pairing_timeout_sec: 30.0
    max_samples: 2000000
    max_pending: 100
    joint_names: ["joint"]

recorder_node:
  ros__parameters:
    out: "pgnn_recording_%Y%m%d_%H%M%S"  # a new bag per run (strftime)
    topics: ["joint_states"]
    storage: "mcap"
    duration: 0.0
    stop_after_idle_sec: 5.0        # the excitation is over: close the bag and announce it (longer than a
                                    # keep-all stream's pause for acknowledgements, up to 3 s: nodes/qos.py)
    flush_period_sec: 1.0           # on disk this often: a killed recorder loses at most this (pgnn-ffw recover)

trainer_node:
  ros__parameters:
    dataset_path: ""                # none: train on the recording announced on recording_done
    model_path: "pgnn_model.safetensors"
    train_on_start: false
    train_on_recording: true
    basis: "r,dr,d2r"
    cost: "p"
    lam: 0.01
    hidden: [5, 5]
    activation: "tanh"
    network_inputs: ""              # "": every derivative the basis uses (README: defaults)
    seed: 0
    lbfgs_iterations: 400
    lbfgs_tolerance: 0.0
    lbfgs_window: 25
    starts: "auto"                  # initial networks tried (auto: 2 with a region, 1 without)
    variable_projection: true
    polish_iterations: 0
    adam_lr: 0.01
    max_iterations: 0
    tolerance: 0.01
    window: 500
    lowpass_hz: 50.0                # twice-differentiated 1 µm encoder steps are noise above it (0: off; auto)
    decimate: 1
    region: ""                      # "", auto, or e.g. "dr=-0.6:0.6"
    outside_weight: 1.0
    outside_samples: 4096
    outside_range: 3.0
    theta_init: "least_squares"
    output_layer_solve: true
    fixed_theta: ""                 # "" trains θ; e.g. "0,1,5" holds it
    validation_folds: 2             # held-out folds: project or not, and does the network help
    drop_unhelpful_network: true    # the model alone where the network is far worse held out
    log_every: 1000
    dataset_columns: ""
    dataset_topic: "joint_states"
    dataset_joint: ""
    dataset_max_gap: 10.0
    dataset_split_at_rest: 0.5
    dataset_grid_tolerance: 0.25
    dataset_min_samples: 28          # the fewest samples the zero-phase filters take

reference_node:
  ros__parameters:
    mode: "excite_then_test"        # the live loop (move | excitation | excite_then_test)
    distance: 1.0                   # the test move: the similar reference of the paper's scenario
    max_velocity: 0.6
    max_acceleration: 1.5
    max_jerk: 15.0
    max_snap: 200.0
    sample_rate: 1000.0
    back_and_forth: true
    joint_name: "joint"
    format: "trajectory"
    period: 0.0
    start_delay: 1.0
    excitation_topic: "feedforward"
    wait_for_recorder: true         # the recorder must see the first sample
    test_count: 2
    max_samples: 2000000
    excitation_moves: 9             # the paper's 9-reference design
    excitation_distance: [0.5, 1.5]
    excitation_velocity: [0.3, 1.0]
    excitation_acceleration: [0.5, 3.0]
    excitation_jerk: [5.0, 30.0]
    excitation_snap: [50.0, 500.0]
    excitation_dwell: 0.25
    excitation_rest: 1.0
    excitation_seed: 0

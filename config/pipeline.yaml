# One section per node of the pipeline (ros2 run ... --ros-args --params-file config/pipeline.yaml).
feedforward_node:
  ros__parameters:
    model_path: ""                # one model for a single joint, or ...
    joint_names: [""]             # ... one model per joint, with model_paths
    model_paths: [""]
    # Π₂ on every model's network output (a J_P,∞ model is always projected).
    # Measured with the paper's J_P filter (seed 0): projection changed open-loop
    # tracking on the similar reference by 0.9x to 2x (README); it hurts J_LS models.
    project_network_output: true
    stream_rate_hz: 0.0           # > 0: play setpoints on 'commands'

plant_node:
  ros__parameters:
    mass: 5.0
    viscous_damping: 1.0
    stribeck_damping: 20.0
    stribeck_alpha: 20.0
    sample_rate: 1000.0
    pairing_timeout_sec: 30.0
    joint_names: ["joint"]

trainer_node:
  ros__parameters:
    dataset_path: ""
    model_path: "model.safetensors"
    cost: "p"
    lam: 0.01
    basis: "r,dr,d2r"
    hidden_layers: [5, 5]
    activation: "tanh"
    seed: 0
    lbfgs_iterations: 50
    max_iterations: 2000
    tolerance: 0.01
    window: 500
    adam_lr: 0.01
    lowpass_hz: 0.0
    decimate: 1
    region: ""                    # issue 4: "" off, "auto", or e.g. "dr=-0.6:0.6"
    outside_weight: 1.0
    outside_samples: 4096
    theta_init: "least_squares"   # or "zero"
    output_layer_solve: true
    fixed_theta: ""               # "" trains θ; e.g. "0,1,5" holds it (one value per basis function)
    train_on_start: false

reference_node:
  ros__parameters:
    distance: 1.0
    max_velocity: 0.6
    max_acceleration: 1.5
    max_jerk: 15.0
    max_snap: 200.0
    sample_rate: 1000.0
    joint_name: "joint"
    format: "trajectory"
    back_and_forth: true
    period: 0.0
    start_delay: 1.0

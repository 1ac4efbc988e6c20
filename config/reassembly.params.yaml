# Every parameter of the reassembly node, with its default. Pass it with
#   reassembly node --config MODEL --ros-args --params-file config/reassembly.params.yaml
# or from launch/reassembly.launch.py. Angles in radians, lengths in the model's unit.
/**:
  ros__parameters:
    solver:
      # Residual norm ||Phi|| counted as assembled, in (0, 1].
      tolerance: 1.0e-10
      # Newton steps allowed in one solve, 1 to 100000.
      max_iterations: 100
      # Wall-clock limit of one solve, seconds, in (0, 3600].
      timeout: 1.0
    # joint_states and /tf of the held design per second, 0 to 1000 (0: only after changes
    # and completions).
    publish_rate: 10.0
    # Put before every frame id in /tf and in headers (no white space).
    frame_prefix: ""
    # Publish /tf; false when robot_state_publisher publishes it from joint_states.
    publish_tf: true
    # The measured coordinates read from joint_states_in (names as on joint_states); empty:
    # every coordinate an input message names. Fixed at start-up.
    actuated: []
    # QoS of joint_states_in: sensor_data (best effort, depth 5: matches every publisher) or
    # reliable (depth 10). Fixed at start-up.
    joint_states_in:
      qos: sensor_data
    # Refuse every change of the held design (dry runs, analyses and reads are served). Fixed
    # at start-up.
    read_only: false
    # Stamps from /clock (rosgraph_msgs/Clock) instead of the system clock. Read at start-up.
    use_sim_time: false
    # Where each accepted design is written (atomically), and resumed from at start-up; empty:
    # none. Fixed at start-up.
    state_file: ""

# policy node parameters (ROS 2 params file: `policy --ros-args --params-file config/policy.yaml`).
# The node also reads this file (from the source tree or share/l2b_nav/config) for its defaults.
policy:
  ros__parameters:
    policy: l2b_sarl             # l2b_sarl (17 actions, may beep) | sarl (9 actions)
    beta: 0.2                    # picks the bundled model l2b_nav/models/<policy>_beta<beta>.pt; 0.1 .. 0.4
    model_path: ""               # a model file to use instead of the bundled one
    num_threads: 1               # torch threads
    observation_timeout: 1.0     # s of ROS time; older observations stop the robot
    latency_report_period: 30.0  # wall s between decision-latency logs (p50/p99)
    use_sim_time: true           # crowd_sim stamps with simulated time and publishes /clock

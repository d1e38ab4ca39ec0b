# policy node parameters (ROS 2 params file: `policy --ros-args --params-file config/policy.yaml`).
# The node also reads this file (from the source tree or share/l2b_nav/config) for its defaults
# (all but use_sim_time, which applies only when the file is given as --params-file).
# The model's own settings (compliance prior, response pooling, beep outcomes) come from its metadata.
policy:
  ros__parameters:
    policy: l2b_sarl             # l2b_sarl (17 actions, may beep) | sarl (9 actions); live: loads the model
    beta: 0.2                    # picks the bundled model l2b_nav/models/<policy>_beta<beta>.pt; 0.1 .. 0.4; live
    model_path: ""               # a model file to use instead of the bundled one; live
    num_threads: 1               # torch threads
    observation_timeout: 1.0     # s (ROS time and wall time): older observations, and silence, stop the robot
    latency_report_period: 30.0  # wall s between decision-latency logs (p50/p99)
    trigger: auto                # stamp (crowd_sim pairs) | rate (timer, robot) | auto: stamp on sim time, else rate
    control_rate: 0.0            # Hz of trigger rate; 0.0 = 1 / time_step of the model (4 Hz)
    prewarm: 0.005               # s before each rate tick: score the latest inputs once (discarded) so the tick finds warm caches; 0 = off
    cmd_vel_frame: body          # body (REP 103) | world (/odom's header.frame_id)
    default_human_radius: 0.3    # m, for /humans clouds without a radius field
    max_human_speed: 2.0         # m/s, clouds without vx, vy: association gate between clouds
    actuation_delay: 0.0         # s, rate trigger: cmd_vel published -> the robot acts on it; ticks decide for then
    detection_noise: 0.0         # m, sigma of the detector's positions: > 0 = Kalman tracks and a 3-sigma margin
    stall_window: 2.0            # s; freezing-robot guard (l2b_nav.learn.progress): force progress after this long without it, among pedestrians who stand still; 0 = off; live
    goal_tiebreak: 0.01          # value margin; goal tie-break (l2b_nav.learn.progress): where nobody is within 2 m, the action nearest the goal among those within this margin of the best; 0 = off; live
    site_memory: false           # remember over the goals whether this site's crowd obeys beeps (l2b_nav.learn.site): trusted sites start each goal with the bundled beep-trusting model (l2b_sarl_beta0.2_paperworld.pt), judged over the newest 250 observed pedestrians at trust 0.95, no probing beeps; set at start
    site_memory_file: ""         # site_memory: JSON file keeping the site's memory across restarts; "" = this process only; set at start
    cmd_vel_stamped: false       # true: /cmd_vel is geometry_msgs/TwistStamped (stamp: the time the command was decided for; crowd_sim's cmd_vel_stamped must match); set at start
    base_frame: base_link        # header.frame_id of a TwistStamped /cmd_vel in the body frame
    goal_tolerance: 0.0          # m: within this of the goal the robot stops and goal_status says reached; 0.0 = robot_radius (the paper's success test); live
    kinematics: holonomic        # the robot: holonomic | unicycle (differential drive); the model must cover it; set at start
    robot_radius: 0.3            # m, the robot's radius (paper 0.3); the model must cover it; set at start
    v_pref: 1.0                  # m/s, the robot's top speed (paper 1.0); the model must cover it; set at start
    omega_max: 0.0               # rad/s, unicycle top turn rate; 0.0 = no limit; set at start
    accel_max: 0.0               # m/s^2, linear acceleration limit of the commands; 0.0 = none (the paper's robot); set at start
    angular_accel_max: 0.0       # rad/s^2, unicycle angular acceleration limit; 0.0 = none; set at start
    humans_type: PointCloud2     # humans topic type: PointCloud2 | PoseArray (a people detector, e.g. DR-SPAAM; positions only); set at start
    humans_timeout: 0.0          # s, trigger rate: silence on humans (no message, empty or not) this long = detector dead, robot stopped; shorter silence past observation_timeout = nobody in view; 0.0 = observation_timeout
    sensor_frame: ""             # frame_id of detections in the sensor's frame (e.g. laser), placed with the odometry at their stamp + the offset below; "" = none
    sensor_x: 0.0                # m, the sensor's position in the body frame (forward)
    sensor_y: 0.0                # m (left)
    sensor_yaw: 0.0              # rad, the sensor's yaw in the body frame
    use_sim_time: true           # crowd_sim stamps with simulated time and publishes /clock

# crowd_sim node parameters (ROS 2 params file: `crowd_sim --ros-args --params-file config/crowd_sim.yaml`).
# The node also reads this file (from the source tree or share/l2b_nav/config) for its defaults.
# Environment parameters are those of config/env.yaml (l2b_nav.sim.EnvConfig) with the same values;
# write floats with a decimal point (ROS parameters are typed: 1 is an integer, 1.0 a double).
crowd_sim:
  ros__parameters:
    # -- node --
    mode: lockstep            # lockstep (deterministic, waits for the policy) | realtime (timer)
    real_time_factor: 1.0     # realtime: simulated seconds per wall-clock second
    episodes: 0               # episodes to run, then idle; 0 = run forever
    first_case: 0             # test-case index of the first episode (same seeds as `python -m l2b_nav eval`)
    cmd_timeout: 2.0          # wall s; realtime: stale command -> stop; lockstep: wait, then step with a stop
    frame_id: map             # fixed frame of poses
    plots_dir: ""             # write a trajectory PNG per episode into this folder ("" = none)
    cmd_vel_frame: body       # /cmd_vel linear.x/y: body (REP 103, robot frame) | world (frame_id)
    substeps: 1               # realtime: world steps per time_step (finer motion; a beep lasts time_step)
    cmd_vel_stamped: false    # true: /cmd_vel is geometry_msgs/TwistStamped (as the policy's cmd_vel_stamped); set at start
    # -- environment (config/env.yaml) --
    num_humans: 5
    time_step: 0.25
    time_limit: 25.0
    circle_radius: 4.0
    start_noise: 1.0
    human_radius: 0.3
    robot_radius: 0.3
    v_pref: 1.0
    human_v_pref: 1.0
    discomfort_dist: 0.2
    beep_range: 1.0
    alpha: 0.1
    collision_penalty: -0.25
    success_reward: 1.0
    beta: 0.2
    eta: 0.5
    reaction: evac
    compliance: 1.0
    escape_speed: 1.5
    beep_zone: front
    robot_visible: false
    beep: true
    neighbor_dist: 10.0
    max_neighbors: 10
    time_horizon: 5.0
    time_horizon_obst: 5.0
    rvo_radius_margin: 0.01
    kinematics: holonomic
    omega_max: 2.0
    accel_max: 0.0
    angular_accel_max: 0.0
    sensor_range: 0.0
    fov: 360.0
    occlusion: false
    position_noise: 0.0
    miss_rate: 0.0

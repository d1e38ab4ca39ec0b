# l2b_nav environment parameters (l2b_nav.sim.EnvConfig). Each line names its source.
num_humans: 5            # N; paper Sec. V-A evaluates 5, 10, 15, 20 (allowed 0..50)
time_step: 0.25          # s; CrowdNav env.config time_step
time_limit: 25.0         # s; t_lim of Eq. (6); CrowdNav env.config time_limit
circle_radius: 4.0       # m; paper Sec. V-A ("radius of circle ... 4.0 m")
start_noise: 1.0         # start/goal noise U[-0.5,0.5)*v_pref*start_noise per axis; CrowdNav circle crossing
human_radius: 0.3        # m; paper Sec. V-A "size 0.3 m" (CrowdNav uses it as radius)
robot_radius: 0.3        # m; r_c, paper Sec. V-A
v_pref: 1.0              # m/s; robot preferred speed, paper Sec. V-A
human_v_pref: 1.0        # m/s; ORCA max_speed of humans, CrowdNav
discomfort_dist: 0.2     # m; d_disc of Eq. (7), paper Sec. V-A (surface distance, as CrowdNav)
beep_range: 1.0          # m; r_b of Eq. (7)-(9), paper Sec. V-A
alpha: 0.1               # decay of the goal reward, Eq. (6), paper Sec. V-A
collision_penalty: -0.25 # R_e on collision, Eq. (6)
success_reward: 1.0      # R_e at the goal before decay, Eq. (6)
beta: 0.2                # path-clearing penalty factor of Eq. (7); paper default 0.2, sweep 0.1..0.4
eta: 0.5                 # discomfort penalty factor of Eq. (7), paper Sec. V-A
# (R_s of Eq. 7 is multiplied by time_step, as CrowdNav scales discomfort; its beep term measures d_t between centres, as Eq. 8-9)
reaction: evac           # beep reaction: gaussian = Eq. (8)-(9); evac = authors' ERVO push (docs/results.md); steer = push through ORCA
compliance: 1.0          # share of pedestrians that react to beeps at all (drawn per episode from the case seed); 1.0 = paper world
escape_speed: 1.5        # m/s; reaction steer: speed cap of a beeped pedestrian for that step
beep_zone: front         # front = half-disc ahead of the robot (Fig. 3); full = whole disc of radius r_b
robot_visible: false     # humans ignore the robot, as in all of CrowdNav's published results
beep: true               # 17-action set with beeps (L2B-SARL); false = SARL's 9 actions
neighbor_dist: 10.0      # m; ORCA, CrowdNav env.config
max_neighbors: 10        # ORCA, CrowdNav
time_horizon: 5.0        # s; ORCA, CrowdNav
time_horizon_obst: 5.0   # s; ORCA, CrowdNav
rvo_radius_margin: 0.01  # m; CrowdNav adds 0.01 to radii inside RVO2
kinematics: holonomic    # holonomic = the paper's robot, velocity (vx, vy) set instantly; unicycle = differential drive (v, omega), exact arcs (issue 38; CrowdNav++ agent.py)
omega_max: 2.0           # rad/s; unicycle turn-rate limit; issue 38's probe turned at 2 rad/s (holonomic: unused)
accel_max: 0.0           # m/s^2; limit of the speed change per step, 0 = unlimited (the paper's robot; unicycle recipe: config/train_unicycle.yaml)
angular_accel_max: 0.0   # rad/s^2; unicycle limit of the turn-rate change per step, 0 = unlimited (holonomic: unused)
sensor_range: 0.0        # m; people sensor range from the robot's centre, 0 = unlimited (the paper's ideal sensor; CrowdNav++ trains with 5 m); sense.sensor
fov: 360.0               # deg; field of view around the heading (holonomic: direction of motion, towards the goal at rest); 360 = all around
occlusion: false         # true: a pedestrian whose centre bearing a nearer pedestrian's disc covers is hidden (a 2D lidar at the robot's centre)
position_noise: 0.0      # m; Gaussian sigma per axis of a detection (DSRNN trains with 0.1); velocities then come from the tracker
miss_rate: 0.0           # probability that a detection is missed per frame (DSRNN: 0.3 unobservable)

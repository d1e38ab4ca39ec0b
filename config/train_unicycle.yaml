# The differential-drive recipe (issue 38): config/train.yaml with a unicycle robot. `python -m l2b_nav train --config
# config/train_unicycle.yaml --policy l2b_sarl --beta 0.2 --seed S` (and --policy sarl) trains the bundled *_unicycle models.
policy: l2b_sarl          # sarl | l2b_sarl (paper Sec. V-A)
beta: 0.2                 # Eq. (7) path-clearing factor; paper default 0.2
seed: 0
env: {kinematics: unicycle, omega_max: 2.0, accel_max: 2.0}  # differential drive turning at <= 2 rad/s (issue 38 probe), speed change <= 0.5 m/s per step (Nav2-like 2 m/s^2); turn-rate change unlimited
gamma: 0.9                # discount, paper Sec. V-A
# imitation learning (paper: 3k ORCA episodes, Adam lr 0.01, 50 epochs) -- scaled to this machine
il_episodes: 1000         # paper 3000; 1000 reach the same start here
il_densities: [5, 10, 15, 20]
il_epochs: 10             # paper 50
il_lr: 0.001              # paper 0.01; with Adam that leaves 93 % of the embedding units dead and collapses seeds
il_batch: 100             # CrowdNav train.config
il_safety_space: 0.15     # CrowdNav IL ORCA safety space
il_in_replay: true        # CrowdNav: demonstrations stay in the replay memory (target = their return) until RL overwrites them
# V-learning (paper: Adam lr 0.001, batch 100, 20k episodes, eps 0.5->0.1 over the first 5k)
rl_episodes: 10000        # paper 20000; config/train.yaml 4000: the differential drive reached 0.912 at N = 20 with it (docs/results.md), budget <= 25 min
rl_lr: 0.001              # paper
batch_size: 200           # paper 100; twice the batch in half the updates: the same samples per step, 1.4x faster in bf16
num_envs: 32              # worlds stepped together (one forward pass for all lookaheads)
grad_steps_per_step: 2    # TD updates per batched environment step (2 of batch 200: the samples of 4 of batch 100, faster in bf16)
target_update_steps: 250  # gradient steps between target-network copies (fixed target, Mnih 2015)
replay_capacity: 100000   # CrowdNav capacity
eps_start: 0.5            # paper
eps_end: 0.05             # paper 0.1; V-learning learns the epsilon-greedy value: 0.1 -> 2-4 m detours
eps_fraction: 0.25        # paper: first 5k of 20k episodes
curriculum:               # [start fraction, densities]; paper: N=10 then N=20; here all N after half
  - [0.0, [10]]
  - [0.5, [5, 10, 15, 20]]
bf16_acting: auto         # bf16 autocast for the acting forward pass where the CPU has bf16 (AMX, AVX512-BF16), else fp32
val_every: 500            # episodes between validations (val stream, greedy)
val_from: 0.75            # validate from 3,000 of 4,000 episodes on: every run of the pooled sweep selected a checkpoint >= 3,000; 0 = from the start
val_cases: 100            # validation cases per density
val_densities: [5, 10, 15, 20]
checkpoint_every: 1000
final_eval_cases: 500     # test cases per N for the table in model.json (reporting only)
final_eval_densities: [5, 10, 15, 20]
bf16_learning: auto       # bf16 autocast in TD updates where the CPU has bf16 (pays off for large batches there), else fp32
lr_final_fraction: 0.1    # linear learning-rate decay to this fraction of rl_lr by the last episode
closest_only: false       # true: the value net sees only the closest pedestrian (the paper's Eq. 11 crowd-agent state); false: SARL's attention over all (docs/training.md)
value_bound: true         # clip V(s') in the lookahead to the return Eq. 6 still allows at t' (V is time-blind
# worlds in which a beep may fail (issue 11 episode k of training and validation case k
# run in env_mix[k % 4]; the final test table stays in the paper's world (env.yaml: evac, compliance 1.0)
env_mix:
  - {}                    # evac, every pedestrian reacts (the paper's world)
  - {compliance: 0.5}     # evac, half of the pedestrians ignore every beep
  - {compliance: 0.0}     # nobody reacts
  - {reaction: steer}     # the push goes through ORCA (pedestrians cannot step into each other), <= escape_speed
response_tracking: true   # per-pedestrian response estimate from observed velocities after beeps (learn.response), also a value-network input (learn.features)
compliance_prior: 0.0     # assumed response of a pedestrian not yet beeped; config/train.yaml 0.5. A differential drive cannot dodge a pedestrian who ignores a beep it counted on: the prior-0.5 model decided with 0.0 went from 0.915 to 0.955 success at N = 20 (paper world) and 0.815 to 0.875 (nobody reacts) on 200 validation cases (docs/results.md)
response_pooling: 0.1     # > 0: a pedestrian not yet beeped gets the crowd's mean observed response, the prior worth this many observations (learn.response); chosen on validation
beep_outcomes: true       # V(s') of a beep reaching unverified pedestrians = p V(they react) + (1 - p) V(they do not), each s' with the response features it would show (learn.planner)

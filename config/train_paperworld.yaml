# The older recipe of two bundled models: sarl.pt (policy sarl, seed 3) and l2b_sarl_beta0.2_paperworld.pt
# (policy l2b_sarl, beta 0.2, seed 5), the beep-trusting model behind site memory. It trains in the paper's world
# alone, without per-pedestrian response tracking, with TD updates of batch 100 in fp32, and validates from the
# start. `python -m l2b_nav train --config config/train_paperworld.yaml --policy sarl --seed 3` retrains sarl.pt.
# Those two runs updated on padded batches; this code always updates on real humans only (equal up to rounding).
policy: l2b_sarl
beta: 0.2
seed: 0
env: {}
gamma: 0.9
il_episodes: 1000
il_densities: [5, 10, 15, 20]
il_epochs: 10
il_lr: 0.001
il_batch: 100
il_safety_space: 0.15
il_in_replay: true
rl_episodes: 4000
rl_lr: 0.001
batch_size: 100
num_envs: 32
grad_steps_per_step: 4
target_update_steps: 500
replay_capacity: 100000
eps_start: 0.5
eps_end: 0.05
eps_fraction: 0.25
curriculum:
  - [0.0, [10]]
  - [0.5, [5, 10, 15, 20]]
bf16_acting: auto
val_every: 500
val_from: 0.0
val_cases: 100
val_densities: [5, 10, 15, 20]
checkpoint_every: 1000
final_eval_cases: 500
final_eval_densities: [5, 10, 15, 20]
bf16_learning: false
lr_final_fraction: 0.1
closest_only: false
value_bound: true
env_mix: []
response_tracking: false
compliance_prior: 1.0
response_pooling: 0.0
beep_outcomes: false

# PPO on the batched analytic backend (``shapeball train --backend analytic -f agents/hyperparams/ppo_batched.yml``),
# rl-zoo3's format. 256 worlds x 64 steps = 16384 steps per update, 10 epochs of minibatches of 1024
# (with 5 epochs of 4096, 16x fewer gradient steps, ShapeBall-v2 had 9 % success at 5M steps; this: 100 % by 1.3M).
# Observations are scaled by fixed bounds (ScaleObservation); VecNormalize normalises the reward only, so a
# trained model needs no statistics at inference. Budgets (n_timesteps) are what 1 shared CPU core allowed in
# benchmarks/train_rl.py (see benchmarks/results/rl/).
ShapeBall-v2: &goal
  n_timesteps: !!float 3e6
  policy: 'MultiInputPolicy'
  n_envs: 256
  normalize: "dict(norm_obs=False, norm_reward=True)"
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

ShapeBallObstacle-v2: *goal

ShapeBallVelocityField-v2: &field
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  n_envs: 256
  normalize: "dict(norm_obs=False, norm_reward=True)"
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsor
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

ShapeBallLimitCycle-v2: *field

ShapeBallMulti-v2: &multi
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  n_envs: 256
  normalize: "dict(norm_obs=False, norm_reward=True)"
  env_wrapper:
    - agents.wrappers.ActionMapWrapper:
        action: repulsors
    - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-0.5)"

ShapeBallFormation-v2: *multi

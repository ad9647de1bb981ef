algo: ppo
env_id: ShapeBall-v0
seed: 1
n_timesteps: 30000
action: null
action_kwargs: {}
her: false
overrides: {}
hyperparams_file: null
vec_env: dummy
eval_freq: 2000
n_eval_episodes: 4
checkpoint_freq: 5000
torch_threads: 1
hyperparams:
  n_timesteps: 30000
  policy: MultiInputPolicy
  n_envs: 2
  env_wrapper:
  - agents.wrappers.ActionMapWrapper:
      action: repulsor
  - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  shapeball: 0.1.0

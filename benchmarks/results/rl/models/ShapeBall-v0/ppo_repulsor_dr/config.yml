algo: ppo
env_id: ShapeBall-v0
seed: 1
n_timesteps: 3000000
action: repulsor
action_kwargs: {}
her: false
overrides:
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
      display:
        randomization:
          damping_per_s:
          - 0.0
          - 1.0
          latency_s:
          - 0.0
          - 0.2
          actuator_tau_s:
          - 0.01
          - 0.1
          gain_spread:
          - 0.0
          - 0.1
hyperparams_file: agents/hyperparams/ppo_batched.yml
vec_env: dummy
backend: analytic
n_envs: null
eval_freq: 150000
n_eval_episodes: 32
checkpoint_freq: 600000
torch_threads: 1
hyperparams:
  n_timesteps: 3000000
  policy: MultiInputPolicy
  n_envs: 256
  normalize: dict(norm_obs=False, norm_reward=True)
  env_wrapper:
  - agents.wrappers.ActionMapWrapper:
      action: repulsor
  - agents.wrappers.ScaleObservation
  env_kwargs:
    config:
      observe_heights: false
      off_surface_penalty: 1000.0
      display:
        randomization:
          damping_per_s:
          - 0.0
          - 1.0
          latency_s:
          - 0.0
          - 0.2
          actuator_tau_s:
          - 0.01
          - 0.1
          gain_spread:
          - 0.0
          - 0.1
  n_steps: 64
  batch_size: 1024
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

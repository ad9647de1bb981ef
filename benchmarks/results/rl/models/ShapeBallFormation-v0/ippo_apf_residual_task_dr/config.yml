env_id: ShapeBallFormation-v0
critic: independent
action: apf_residual
action_kwargs: {}
seed: 2
n_timesteps: 1000000
n_worlds: 128
n_steps: 64
batch_size: 2048
n_epochs: 10
learning_rate: 0.0003
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
net_arch:
- 64
- 64
log_std_init: -1.0
reward_mix: 1.0
velocity_scale_px_s: 5.0
config:
  observe_heights: false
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
lagrangian: null
eval_freq: 100000
n_eval_worlds: 32
checkpoint_freq: 200000
kind: shared_agents
versions:
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu

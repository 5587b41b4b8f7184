# Fast many-env GPU preset with Brax PPO's published halfcheetah hyperparameters: 2048 envs, unroll 20
# collected 8 times per update (unroll_length 160), 32 minibatches, 8 epochs; 8.5 M steps, 3 evaluations.
# PPO as Brax's (benchmarks/README.md, "Learning"): 4 x 32 policy, 5 x 256 value, swish, LeCun-uniform
# init, tanh-squashed normal with a state-dependent scale, clip 0.3, no gradient clipping, Adam eps 1e-8,
# observation statistics updated before the update, GAE over 20-step segments recomputed with the current
# value net in every minibatch, Brax's advantage. Truncations bootstrap from V(true final obs), as the
# paper's PPO (Brax zeroes their TD errors instead: `ppo.truncation: mask`).
# With the flat TD-prioritized buffer at ratio 10 %: 2040 envs instead of 2048, so that 10 % is exactly
# 204 buffer slots (2048 envs would give 205/2048).
name: halfcheetah_fast_prioritized
env: halfcheetah
agent: ppo
total_steps: 8500000
eval: {every: 2850000, episodes: 128}
ppo: {num_envs: 2040, unroll_length: 160, num_minibatches: 32, update_epochs: 8, learning_rate: 0.0006,
      entropy_coef: 0.01, gamma: 0.95, clip_eps: 0.3, max_grad_norm: null, adam_eps: 1.0e-8,
      policy_hidden: [32, 32, 32, 32], value_hidden: [256, 256, 256, 256, 256], activation: swish,
      kernel_init: lecun_uniform, distribution: tanh_normal, obs_stats_update: before,
      gae_segment: 20, recompute_advantages: true, advantage: td_lambda, truncation: bootstrap}
starts: {buffer: flat, ratio: 0.1, horizon: 10, capacity: 20000, prioritized: true, store_every: 8}

# Fast many-env GPU preset with Brax PPO's published halfcheetah hyperparameters: 2048 envs, unroll 20
# collected 8 times per update (unroll_length 160), 32 minibatches, 8 epochs; 8.5 M steps, 3 evaluations.
# With the flat TD-prioritized buffer at ratio 10 %: 2040 envs instead of 2048, so that 10 % is exactly
# 204 buffer slots (2048 envs would give 205/2048).
name: halfcheetah_fast_prioritized
env: halfcheetah
agent: ppo
total_steps: 8500000
eval: {every: 2850000, episodes: 128}
ppo: {num_envs: 2040, unroll_length: 160, num_minibatches: 32, update_epochs: 8, learning_rate: 0.0006,
      entropy_coef: 0.01, gamma: 0.95, hidden: [64, 64]}
starts: {buffer: flat, ratio: 0.1, horizon: 10, capacity: 20000, prioritized: true, store_every: 8}

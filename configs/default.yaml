# The small default (`python train.py`): PPO on PointMass, about 3 minutes on 2 CPU cores.
# One vmapped program runs 2 seeds x 2 start ratios: 0 (the baseline) and 10 % from a flat
# TD-prioritized start buffer with horizon 10. 30 envs, so that 10 % is exactly 3 buffer slots.
name: default
env: point_mass
agent: ppo
total_steps: 500000
num_seeds: 2
ratios: [0.0, 0.1]
eval: {every: 20000, episodes: 16}
ppo: {num_envs: 30, unroll_length: 64, num_minibatches: 8, update_epochs: 4, learning_rate: 0.001}
starts: {buffer: flat, horizon: 10, prioritized: true, capacity: 4096, store_every: 4}

# The small default (`python train.py`): PPO on PointMass, a few minutes on 2 CPU cores.
name: default
env: point_mass
agent: ppo
total_steps: 300000
num_seeds: 2
eval: {every: 20000, episodes: 16}
ppo: {num_envs: 32, unroll_length: 64, num_minibatches: 8, update_epochs: 4, learning_rate: 0.001}
starts: {buffer: flat, ratio: 0.1, horizon: 10, prioritized: true, capacity: 4096, store_every: 4}

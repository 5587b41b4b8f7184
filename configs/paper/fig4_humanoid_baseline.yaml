# Paper Figure 4 (humanoid, PPO, 5 seeds): baseline. Ratio 10 %, capacity 20,000, alpha 0.4, eps 1e-6 (paper 5.2).
# Sample-efficiency preset: 2048-step rollouts (16 envs x 128), 10 epochs of minibatches of 64, lr 1e-4.
name: fig4_humanoid_baseline
env: humanoid
agent: ppo
total_steps: 1000000
num_seeds: 5
eval: {every: 20480, episodes: 8}
ppo: {num_envs: 16, unroll_length: 128, num_minibatches: 32, update_epochs: 10, learning_rate: 0.0001}
starts: {buffer: none}

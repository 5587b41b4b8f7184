# Paper Figure 4 (halfcheetah, PPO, 5 seeds): baseline. Ratio 10 %, capacity 20,000, alpha 0.4, eps 1e-6 (paper 5.2).
# Sample-efficiency preset, 10 epochs of minibatches of 64, lr 1e-4, with rollouts of 1,920 steps
# (20 envs x 96; Baselines: 2,048 from one env): 20 envs make the 10 % ratio exact in slots mode
# (2 buffer slots; 16 envs would give 2/16 = 12.5 %), and 1,920 = 30 minibatches of 64. Evaluation
# every 19,200 steps (10 rollouts); the run ends at the first evaluation at or past 1M steps (1,017,600).
name: fig4_halfcheetah_baseline
env: halfcheetah
agent: ppo
total_steps: 1000000
num_seeds: 5
eval: {every: 19200, episodes: 8}
# The paper's PPO head, pinned: Baselines' clipped Gaussian with a free state-independent log-std
# (the config default; the demo's tanh-normal head explores better: docs/baseline.md).
ppo: {num_envs: 20, unroll_length: 96, num_minibatches: 30, update_epochs: 10, learning_rate: 0.0001,
      distribution: gaussian}
starts: {buffer: none}

# Paper Figure 2 left on FetchReachJoints (4-joint control; PPO, 10 seeds): episodic buffer at ratios
# 10/20/40/60 %, swept in one vmapped program with the seeds. Main capacity 100, sub capacity 10,
# buffered starts after 10,000 training steps (paper 5.1).
# PPO as paper 5.1: lr 1e-4, clip 0.2, GAE 0.95, gamma 0.99, 2x64 tanh nets, partial-episode bootstrapping.
# Rollouts of 2,000 steps (20 envs x 100 steps: two full 50-step episodes per env), 10 epochs of 40
# minibatches of 50 (Baselines: 2,048 steps, 32 minibatches of 64; 2,000 makes the 10/20/40/60 % slot
# ratios exact at 20 envs: 2/4/8/12 buffer slots).
# Total steps: the paper does not print Figure 2's axis; 1M steps (20,000 episodes) is our choice.
# Evaluation: one episode (paper), deterministic (mean action). The paper evaluates PPO every 200
# steps; we evaluate every 10,000 steps (5 rollouts) so the curve has 100 points.
name: fig2_fetch_reach_joints_ppo_episodic
env: fetch_reach_joints
agent: ppo
total_steps: 1000000
num_seeds: 10
checkpoint_every: 10             # evaluations between checkpoints (every 10 % of the run)
eval: {every: 10000, episodes: 1}
# The paper's PPO head, pinned: Baselines' clipped Gaussian with a free state-independent log-std
# (the config default; the demo's tanh-normal head explores better: docs/baseline.md).
ppo: {num_envs: 20, unroll_length: 100, num_minibatches: 40, update_epochs: 10, learning_rate: 0.0001,
      entropy_coef: 0.0, deterministic_eval: true,
      distribution: gaussian}
starts: {buffer: episodic, num_main: 100, num_sub: 10, start_after: 10000}
ratios: [0.1, 0.2, 0.4, 0.6]

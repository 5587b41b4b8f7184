# Paper Figure 2 left (FetchReach, PPO, 10 seeds): episodic buffer at ratios 10/20/40/60 %, swept in one
# vmapped program with the seeds. Main capacity 100, sub capacity 10, buffered starts after 10,000
# training steps (paper 5.1).
# PPO as paper 5.1: lr 1e-4, clip 0.2, GAE 0.95, gamma 0.99, 2x64 tanh nets, partial-episode bootstrapping.
# Rollouts of 2,000 steps (20 envs x 100 steps: two full 50-step episodes per env), 10 epochs of 40
# minibatches of 50 (Baselines: 2,048 steps, 32 minibatches of 64; 2,000 makes the 10/20/40/60 % slot
# ratios exact at 20 envs: 2/4/8/12 buffer slots).
# Total steps: the paper does not print Figure 2's axis; 300k steps (6,000 episodes) is our choice: every
# arm of a reduced run (3 seeds) was at 100 % success by 150k (README, "Figure 2"), so steps past that
# would only add flat curve.
# Evaluation: one episode (paper), deterministic (mean action). The paper evaluates PPO every 200
# steps; we evaluate after every 2,000-step rollout (150 points), since the arms differ by a few
# thousand steps in when they learn.
name: fig2_fetch_reach_ppo_episodic
env: fetch_reach
agent: ppo
total_steps: 300000
num_seeds: 10
checkpoint_every: 25             # evaluations between checkpoints (every 50k steps)
eval: {every: 2000, episodes: 1}
ppo: {num_envs: 20, unroll_length: 100, num_minibatches: 40, update_epochs: 10, learning_rate: 0.0001,
      entropy_coef: 0.0, deterministic_eval: true}
starts: {buffer: episodic, num_main: 100, num_sub: 10, start_after: 10000}
ratios: [0.1, 0.2, 0.4, 0.6]

# Figure 2 where the goal is rare (issue 30, docs/dial.md): Figure 2's PPO baseline arm, unchanged but for
# the env, the budget, the evaluation and the seeds. The env is FetchReach with the goal radius 0.03
# (`fetch_reach_r030`: uniform-random actions touch the goal in 6.6 % of episodes, against 14.3 % at the
# paper's 0.05): the hardest setting of the dial at which the PPO baseline learns within 400k steps
# (6/6 seeds at 90 % greedy success, 241k steps; at 0.015 none in 400k).
# Budget: the dial's (400k steps per run). Seeds 4000 and up: used for nothing else.
# Evaluation greedy (the mean action), as the dial: at a 3 cm radius the paper's sampled actions measure the
# policy's noise more than what it learned. 20 episodes every 4,000 steps, as Figure 2.
name: fig2_rare_fetch_reach_r030_ppo_baseline
env: fetch_reach_r030
seed: 4000
agent: ppo
total_steps: 400000
num_seeds: 10
checkpoint_every: 10             # evaluations between checkpoints
eval: {every: 4000, episodes: 20}
# The paper's PPO head, pinned: Baselines' clipped Gaussian with a free state-independent log-std
# (the config default; the demo's tanh-normal head explores better: docs/baseline.md).
ppo: {num_envs: 20, unroll_length: 100, num_minibatches: 40, update_epochs: 10, learning_rate: 0.0001,
      entropy_coef: 0.0, deterministic_eval: true, value_clip: false,
      distribution: gaussian}
starts: {buffer: none}

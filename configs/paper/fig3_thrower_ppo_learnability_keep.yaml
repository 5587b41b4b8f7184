# Not a paper arm: fig3_thrower_ppo_learnability.yaml with `learn_keep: 0.25` (rules/learnability.py): up to 1,024
# of the 4,096 slots held by the most learnable states solved at least once, which the FIFO's writes skip. The
# share was chosen before any run with it (none tuned); the rest is that arm's, whose header follows.
# Not a paper arm: Figure 3's episodic arm (fig3_thrower_ppo_episodic.yaml: thrower_hard, PPO as paper 5.1.2,
# 80 envs x 25 steps, evaluation of 8 stochastic episodes every 2,000 steps, the seed filter of 50,000 steps)
# with the learnability start rule (docs/rules.md, issue 41) in place of the episodic buffer, at the same
# ratio (40 %: 32 of the 80 slots) and the same start after 1,000 steps; the rule's defaults, as on every
# other row of docs/rules.md, none tuned here. It stores visited states as the flat buffer does: every 4th
# step, 4,096 slots per seed, a buffered start running at most 50 of the 100-step episode (half of it, as on
# the demo: 25 of 50).
# Seeds 7000-7063, never used for anything else on this env: 64, which at the paper arms' filter rates
# (62/144 and 55/168 kept) keeps ~21-28.
name: fig3_thrower_ppo_learnability_keep
env: thrower_hard
agent: ppo
total_steps: 2500000
num_seeds: 64
seed: 7000
checkpoint_every: 125            # evaluations between checkpoints (every 250k steps)
eval: {every: 2000, episodes: 8}
ppo: {num_envs: 80, unroll_length: 25, num_minibatches: 40, update_epochs: 10, learning_rate: 0.001,
      entropy_coef: 0.02, deterministic_eval: false, distribution: gaussian_raw}
starts: {buffer: learnability, ratio: 0.4, horizon: 50, capacity: 4096, store_every: 4, start_after: 1000,
         learn_keep: 0.25}

# Paper Figure 3 (Thrower, PPO, 42 seeds after the seed filter): baseline, no start buffer.
# Env thrower_hard, as hard as the paper's (envs/thrower.py, "Variants"): random hits 7x rarer than on
# `thrower` (0.037 % of episodes), and Gym's torque cost 0.002 |a|^2 charged on the unclipped action, which
# PPO hands to the env as Baselines does (ppo.distribution gaussian_raw; openai/baselines#121).
# PPO as paper 5.1.2: lr 1e-3, entropy 0.02, 2.5M steps, clip 0.2, GAE 0.95, gamma 0.99, 2x64 tanh nets.
# Rollouts of 2,000 steps split over 80 envs x 25 steps (Baselines: 2,048 steps from one env), 10 epochs
# of 40 minibatches of 50: the update matches the sample-efficiency preset while the rollout is 25
# sequential steps instead of 2,048, so the many-seed sweep is short on one GPU. 2,000 steps per rollout
# put one evaluation exactly every 2,000 training steps (paper), 1,250 in all.
# Evaluation: 8 stochastic episodes (sampled actions, paper 5.1.2); a round succeeds if any of the 8
# hits the goal (metric eval_any_success). Seeds are filtered after the run (mjx_starts.reproduce):
# only seeds with a training goal hit from an original start in their first 50,000 steps count.
# Seeds run: 144, so that at least 42 are kept. Measured hit rate: 8/16 seeds (the CPU-scale run of
# docs/figure3.md: this config's first 50,000 steps for seeds 0-15, 2-core CPU,
# 2026-12-15). 144 is the smallest multiple of 8 that keeps 42 with probability 0.95 under that rate's
# uncertainty (mjx_starts.reproduce.seeds_needed, Beta-Binomial predictive).
name: fig3_thrower_ppo_baseline
env: thrower_hard
agent: ppo
total_steps: 2500000
num_seeds: 144
checkpoint_every: 125            # evaluations between checkpoints (every 250k steps; saving 1,250 times would cost minutes)
eval: {every: 2000, episodes: 8}
ppo: {num_envs: 80, unroll_length: 25, num_minibatches: 40, update_epochs: 10, learning_rate: 0.001,
      entropy_coef: 0.02, deterministic_eval: false, distribution: gaussian_raw}
starts: {buffer: none}

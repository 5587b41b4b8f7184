# Paper Figure 2 right (FetchReach, DDPG, 5 seeds): episodic buffer at ratios 10/20/40/60 %, swept in one
# vmapped program with the seeds. Main capacity 100, sub capacity 10, buffered starts after 10,000
# training steps (paper 5.1).
# DDPG as paper 5.1: 3x64 nets, Polyak 0.99, lr 1e-3, batch 256, adaptive parameter noise (Baselines).
# 10 envs x 50 steps per iteration (the perturbation is resampled each iteration, about once per
# 50-step episode), 250 gradient steps per iteration: 0.5 updates per env step, as Baselines' DDPG
# (100 rollout steps, 50 train steps per cycle). 10 envs make the 10/20/40/60 % slot ratios exact.
# Total steps: the paper does not print Figure 2's axis; 200k steps (4,000 episodes) is our choice.
# Evaluation: one greedy episode every 2,000 steps (paper), 100 points. Replay capacity = the whole run.
name: fig2_fetch_reach_ddpg_episodic
env: fetch_reach
agent: ddpg
total_steps: 200000
num_seeds: 5
checkpoint_every: 10             # evaluations between checkpoints (every 10 % of the run)
eval: {every: 2000, episodes: 1}
ddpg: {num_envs: 10, steps_per_update: 50, updates_per_step: 250, batch_size: 256, replay_capacity: 200000,
       warmup_steps: 1000, actor_lr: 0.001, critic_lr: 0.001, gamma: 0.99, polyak: 0.99,
       param_noise_std: 0.2, desired_action_std: 0.2, adaption_coef: 1.01, adapt_every: 50}
starts: {buffer: episodic, num_main: 100, num_sub: 10, start_after: 10000}
ratios: [0.1, 0.2, 0.4, 0.6]

# Paper Figure 2 right (FetchReach, DDPG, 5 seeds): baseline, no start buffer.
# DDPG as paper 5.1: 3x64 nets, Polyak 0.99, lr 1e-3, batch 256, adaptive parameter noise (Baselines).
# 10 envs x 50 steps per iteration (the perturbation is resampled each iteration, about once per
# 50-step episode), 250 gradient steps per iteration: 0.5 updates per env step, as Baselines' DDPG
# (100 rollout steps, 50 train steps per cycle). 10 envs make the 10/20/40/60 % slot ratios exact.
# Total steps: the paper does not print Figure 2's axis; 200k steps (4,000 episodes, 100 evaluations
# every 2,000 steps) is our choice. Evaluation: 10 greedy episodes (the paper uses one; more episodes
# only lower the variance of each point). Replay capacity = the whole run.
# Every exploration and conditioning key spelled out (ddpg.PARAM_NOISE_OVERRIDES), so the class defaults
# (Gaussian noise, TD3) do not leak in; it did not learn FetchReach (benchmarks/README.md, "DDPG ablation").
name: fetch_reach_ddpg_baseline
env: fetch_reach
agent: ddpg
total_steps: 200000
num_seeds: 5
eval: {every: 2000, episodes: 10}
ddpg: {num_envs: 10, steps_per_update: 50, updates_per_step: 250, batch_size: 256, replay_capacity: 200000,
       warmup_steps: 1000, actor_lr: 0.001, critic_lr: 0.001, gamma: 0.99, polyak: 0.99,
       param_noise_std: 0.2, desired_action_std: 0.2, adaption_coef: 1.01, adapt_every: 50,
       exploration: param, warmup_random: false, layer_norm: actor, kernel_init: orthogonal, action_l2: 0.0,
       obs_clip: 10.0, twin_critics: false, target_noise: 0.0, policy_delay: 1, clip_target: none}
starts: {buffer: none}

# Paper Figure 2 right (FetchReach, DDPG, 5 seeds): episodic buffer at ratios 10/20/40/60 %, swept in one
# vmapped program with the seeds. Main capacity 100, sub capacity 10, buffered starts after 10,000
# training steps (paper 5.1).
# DDPG as paper 5.1: 3x64 nets, Polyak 0.99, lr 1e-3,
# batch 256, gamma 0.99, observation normalisation; 10 envs x 50 steps per iteration, 250 gradient steps
# per iteration: 0.5 updates per env step, as Baselines' DDPG (100 rollout steps, 50 train steps per
# cycle). 10 envs make the 10/20/40/60 % slot ratios exact.
# Exploration and conditioning: NOT Baselines' adaptive parameter noise, which did not learn this task
# here (0/3 seeds at 90 % in 88k steps; with all of Baselines' conditioning 0/3 in 64k), but what a
# measurement against Stable-Baselines3 found (README "DDPG", benchmarks/README.md "DDPG ablation"):
# Gaussian action noise 0.2 after 1,000 uniform-random steps, PyTorch's fan-in initialisation, no layer
# norm, observations clipped to +-5, and Baselines' HER action penalty 1.0 (keeps the actor off tanh's
# saturated ends, where the failing seeds got stuck). Time limits bootstrap (partial-episode bootstrapping).
# Total steps: the paper does not print Figure 2's axis; 150k steps (on the FetchReach before it was
# matched to the real one, the baseline reached 90 % greedy success at 12k-76k steps in 6 seeds).
# Evaluation: 10 greedy episodes every 2,000 steps (the paper: one; 10 resolve steps-to-90 % per seed). Replay capacity = the whole run.
# TD3's three changes and target clipping (docs/ddpg.md): twin critics (the target from the smaller),
# target smoothing N(0, 0.2^2) clipped to +-0.5, the actor and the targets stepping every 2nd gradient step,
# and the target clipped to [-100, 0], all that rewards of -1 and 0 allow (measured on fresh seeds there;
# the DDPG of 2026-12-17 was seed-fragile, its Q up to +29 where every true value is <= 0).
# The action enters the critic at its input with the observation (SB3's critic), not at its second layer
# as paper 5.1 (`ddpg.PARAM_NOISE_OVERRIDES` puts it back there): on the tuning seeds 1000-1009 it reached
# 90 % greedy success at 14.0k steps (10k grid 18.0k) against 16.2k (22.0k) at the second layer (docs/ddpg.md).
name: fig2_fetch_reach_ddpg_episodic
env: fetch_reach
agent: ddpg
total_steps: 150000
num_seeds: 5
checkpoint_every: 15             # evaluations between checkpoints (every 30k steps)
eval: {every: 2000, episodes: 10}
ddpg: {num_envs: 10, steps_per_update: 50, updates_per_step: 250, batch_size: 256, replay_capacity: 100000,
       warmup_steps: 1000, actor_lr: 0.001, critic_lr: 0.001, gamma: 0.99, polyak: 0.99,
       exploration: gaussian, action_noise_std: 0.2, warmup_random: true, layer_norm: none,
       kernel_init: fan_in_uniform, out_init: default, critic_action_layer: 0, action_l2: 1.0, critic_l2: 0.0,
       obs_clip: 5.0, obs_std_floor: 0.0, time_limit: bootstrap,
       twin_critics: true, target_noise: 0.2, target_noise_clip: 0.5, policy_delay: 2,
       clip_target: reward_range, reward_range: [-1, 0]}
starts: {buffer: episodic, num_main: 100, num_sub: 10, start_after: 10000}
ratios: [0.1, 0.2, 0.4, 0.6]

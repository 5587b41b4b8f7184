# Figure 2 where the goal is rare (issue 30, docs/dial.md): Figure 2's DDPG episodic arm, unchanged but for
# the env, the budget, the evaluation and the seeds. The env is FetchReach with the goal radius 0.03
# (`fetch_reach_r030`: uniform-random actions touch the goal in 6.6 % of episodes, against 14.3 % at the
# paper's 0.05): the hardest setting of the dial at which the PPO baseline learns within 400k steps
# (6/6 seeds at 90 % greedy success, 241k steps; at 0.015 none in 400k).
# Budget: the dial's (80k steps per run). Seeds 4000 and up: used for nothing else.
# Evaluation as Figure 2's DDPG: 10 greedy episodes every 2,000 steps.
name: fig2_rare_fetch_reach_r030_ddpg_episodic
env: fetch_reach_r030
seed: 4000
agent: ddpg
total_steps: 80000
num_seeds: 5
checkpoint_every: 10             # evaluations between checkpoints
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

# DDPG on Brax's MJX inverted_pendulum (dense reward: +1 per step while the pole stands, 1,000 steps): the
# dense-reward check of the agent against Stable-Baselines3's DDPG on Gymnasium's InvertedPendulum-v5
# (benchmarks/anchors/sb3.py --env pendulum; README "DDPG"). The DDPG of Figure 2's configs (SB3's
# conditioning: Gaussian action noise 0.2 after 1,000 uniform-random steps, fan-in init, no layer norm,
# observations clipped to +-5), without the HER action penalty (SB3 has none; Figure 2 keeps it): 10 envs
# x 50 steps then 250 gradient steps, 0.5 per env step as SB3's 100 then 50. 3 seeds x 30k steps, 10
# greedy episodes every 2,500 steps. No start buffer.
# One critic, no target smoothing or delay, no target clipping: the DDPG this config was measured with.
name: inverted_pendulum_ddpg
env: inverted_pendulum
agent: ddpg
total_steps: 30000
num_seeds: 3
checkpoint_every: 0
eval: {every: 2500, episodes: 10}
ddpg: {num_envs: 10, steps_per_update: 50, updates_per_step: 250, batch_size: 256, replay_capacity: 100000,
       warmup_steps: 1000, actor_lr: 0.001, critic_lr: 0.001, gamma: 0.99, polyak: 0.99,
       exploration: gaussian, action_noise_std: 0.2, warmup_random: true, layer_norm: none,
       kernel_init: fan_in_uniform, out_init: default, critic_action_layer: 1, action_l2: 0.0, critic_l2: 0.0,
       obs_clip: 5.0, obs_std_floor: 0.0, time_limit: bootstrap,
       twin_critics: false, target_noise: 0.0, policy_delay: 1, clip_target: none}
starts: {buffer: none}

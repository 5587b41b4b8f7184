# DDPG on Brax's MJX halfcheetah (dense reward): a sanity check of the agent, no start buffer. Meant for the GPU.
# The DDPG of the dense-reward check against Stable-Baselines3 (configs/inverted_pendulum_ddpg.yaml, README
# "DDPG"): Gaussian action noise 0.2 after 10,000 uniform-random steps, fan-in init, no layer norm,
# observations clipped to +-5, no action penalty (Figure 2's FetchReach configs keep Baselines' HER
# penalty, action_l2 1.0). (Until 2026-12-17 this
# file listed Baselines' parameter-noise settings, which the default `exploration: gaussian` ignored.)
# 8 envs x 100 steps per iteration, 400 gradient steps per iteration = 0.5 per env step.
# 1M steps, 3 seeds, 5 greedy evaluation episodes of 1,000 steps every 8,000 steps.
# One critic, no target smoothing or delay, no target clipping: the DDPG this config was measured with.
name: halfcheetah_ddpg
env: halfcheetah
agent: ddpg
total_steps: 1000000
num_seeds: 3
eval: {every: 8000, episodes: 5}
ddpg: {num_envs: 8, steps_per_update: 100, updates_per_step: 400, batch_size: 256, replay_capacity: 1000000,
       warmup_steps: 10000, actor_lr: 0.001, critic_lr: 0.001, gamma: 0.99, polyak: 0.99,
       exploration: gaussian, action_noise_std: 0.2, warmup_random: true, layer_norm: none,
       kernel_init: fan_in_uniform, out_init: default, critic_action_layer: 1, action_l2: 0.0, critic_l2: 0.0,
       obs_clip: 5.0, obs_std_floor: 0.0, time_limit: bootstrap,
       twin_critics: false, target_noise: 0.0, policy_delay: 1, clip_target: none}
starts: {buffer: none}

# DDPG on Brax's MJX halfcheetah (dense reward): a sanity check of the agent, no start buffer.
# Paper 5.1 / Baselines settings; 8 envs x 100 steps per iteration (Baselines' 100-step rollout cycle,
# the perturbation resampled once per cycle), 400 gradient steps per iteration = 0.5 per env step.
# 1M steps, 3 seeds, 5 greedy evaluation episodes of 1,000 steps every 8,000 steps. Meant for the GPU.
name: halfcheetah_ddpg
env: halfcheetah
agent: ddpg
total_steps: 1000000
num_seeds: 3
eval: {every: 8000, episodes: 5}
ddpg: {num_envs: 8, steps_per_update: 100, updates_per_step: 400, batch_size: 256, replay_capacity: 1000000,
       warmup_steps: 10000, actor_lr: 0.001, critic_lr: 0.001, gamma: 0.99, polyak: 0.99,
       param_noise_std: 0.2, desired_action_std: 0.2, adaption_coef: 1.01, adapt_every: 50}
starts: {buffer: none}

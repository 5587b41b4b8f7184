# The small default (`make train`, `python train.py`): the paper's effect in a few minutes on 2 CPU cores.
# Env point_mass_far (envs/point_mass.py, "Variants"): sparse reward (-1 per step, 0 within 0.1 of the goal),
# a start near the left wall 0.9 from a fixed goal, walls instead of termination, heavy damping, 50 steps;
# success = at the goal at the last step, evaluated from the original start only. One vmapped program runs
# 5 seeds x 2 arms: ratio 0 (the baseline) and 40 % of the 30 env slots (12) restarting from a flat
# TD-prioritized start buffer of visited states (horizon 25). PPO: 10 epochs of 30 minibatches of 64 per
# rollout of 1,920 steps, lr 1e-3, entropy 0.05, and Brax's policy head (a tanh-squashed normal, scale
# softplus(net) + 0.001), not the paper's clipped Gaussian with a free log-std (config.PPO's default, which
# the paper's configs keep): the best of five candidates on tuning seeds. Without a buffer it now reaches
# the goal on as many seeds as Brax's own PPO (fresh seeds 7000-7023: 13/24 each), the Gaussian
# head on none; with the buffer 4/6 against our baseline's 1/6 (docs/baseline.md). Seeds 0-4 on the 2-core
# AMD EPYC: buffer 5/5 at 100 %, baseline 3/5.
name: default
env: point_mass_far
agent: ppo
total_steps: 230400
num_seeds: 5
ratios: [0.0, 0.4]
eval: {every: 19200, episodes: 16}
ppo: {num_envs: 30, unroll_length: 64, num_minibatches: 30, update_epochs: 10, learning_rate: 0.001,
      entropy_coef: 0.05, distribution: tanh_normal}
starts: {buffer: flat, horizon: 25, prioritized: true, capacity: 4096, store_every: 4}

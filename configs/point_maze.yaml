# The hard PointMazes (envs/point_maze.py; docs/baseline.md): Gymnasium-Robotics' sparse PointMaze with a
# fixed start and goal cell, 300 steps a UMaze episode (600 on Medium: `env=point_maze_medium_hard`).
# One vmapped program runs 6 seeds x 2 arms: ratio 0 (the baseline) and 40 % of the 30 env slots
# restarting from the learnability rule's buffer (docs/rules.md), each buffered start running half an
# episode (horizon 150; 300 on Medium). PPO: the demo's (configs/default.yaml: 10 epochs of 30 minibatches
# of 64 per rollout of 1,920 steps, lr 1e-3, Brax's tanh-normal head) with Brax PPO's optimizer choices and
# its entropy bonus: clip 0.3, no gradient clipping, Adam eps 1e-8, LeCun-uniform init, entropy 0.02. On
# the hard UMaze's tuning seeds 5000-5005 that reached 90 % on 6/6 where the demo's settings reached 0/6
# (entropy 0.05; at 0.02 alone 2/6, with no gradient clipping alone 1/6, LeCun init alone 3/6, clip 0.3 and
# Adam eps 1e-8 alone 3/6). On the demo's 50-step episodes the same choices lost (0/6 at entropy 0.02 and
# 1/6 at 0.05, against 3/6 on its tuning seeds), so the demo keeps its own.
# Since 2026-12-24 also Brax PPO's update: minibatches of whole 64-step trajectories with the advantages
# recomputed by the current value net (gae_segment 64, recompute_advantages), the observation statistics
# updated before the update, Brax's truncation and TD-lambda advantage, no observation clip. On six more
# tuning seeds (5006-5011, 20 evaluation episodes as Brax's) that reached 90 % on 6/6, the config before 2/6;
# on fresh seeds 7000-7011 9/12 (before: 5/12; Brax's PPO 12/12). On the demo's tuning seeds it changed
# nothing (3/6 either way), so the demo keeps its update too.
name: point_maze
env: point_maze_umaze_hard
agent: ppo
total_steps: 384000
num_seeds: 6
ratios: [0.0, 0.4]
eval: {every: 19200, episodes: 20}
ppo: {num_envs: 30, unroll_length: 64, num_minibatches: 30, update_epochs: 10, learning_rate: 0.001,
      entropy_coef: 0.02, distribution: tanh_normal, clip_eps: 0.3, max_grad_norm: null, adam_eps: 1.0e-8,
      kernel_init: lecun_uniform, gae_segment: 64, recompute_advantages: true, obs_stats_update: before,
      truncation: mask, advantage: td_lambda, obs_clip: 1.0e+6}
starts: {buffer: learnability, horizon: 150, capacity: 4096, store_every: 4}

"""FetchReach's task: the numbers the MJX env (`envs/fetch_reach.py`) and its native replica
(`benchmarks/anchors/our_fetch_reach.py`, run without JAX in `make anchors`) share, in one place.

Imports nothing, so the replica can read it where only numpy and MuJoCo are installed.
"""

import os

XML = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fetch_reach.xml")
EPISODE_LENGTH = 50  # steps; the time limit (enforced by the restarts wrapper, not by the env)
N_SUBSTEPS = 4  # MuJoCo steps of 10 ms per env step
ACTION_SCALE = 0.05  # m of servo target per unit of action
TARGET_RANGE = 0.15  # goals: uniform offsets in this cube around the start gripper position
DISTANCE_THRESHOLD = 0.05  # m: the goal radius of the reward and success
NUM_GOAL_DRAWS = 8  # draws before the fallback that pushes the last one out of the radius

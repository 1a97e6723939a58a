"""
Peak memory of an ACER model on an Atari game with its replay buffer full: every buffer array written once, so that
every page is resident (the OS allocates the arrays lazily, so a fresh buffer costs little until it fills).

    python scripts/replay_memory.py --env PongNoFrameskip-v4 --n-envs 16 --buffer-size 1000000
"""

import argparse
import resource

import ale_py
import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.vec_env import VecFrameStack

from sb3_acer import ACER


def peak_rss_mb() -> float:
    """The peak resident set size of this process, in MB (``ru_maxrss`` is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="PongNoFrameskip-v4")
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--buffer-size", type=int, default=1_000_000, help="transitions over all envs")
    parser.add_argument("--learn-steps", type=int, default=640, help="training steps after the buffer is filled")
    args = parser.parse_args()
    th.set_num_threads(1)
    gym.register_envs(ale_py)
    env = VecFrameStack(make_atari_env(args.env, n_envs=args.n_envs, seed=0), n_stack=4)
    model = ACER("CnnPolicy", env, n_steps=20, buffer_size=args.buffer_size, replay_start=0, device="cpu", seed=0)
    print(f"model built, buffer arrays not yet touched: peak RSS {peak_rss_mb():.0f} MB")
    total = 0
    for name, value in vars(model.replay_buffer).items():
        if isinstance(value, np.ndarray):
            value.fill(0)  # write every page, as a full buffer has
            total += value.nbytes
            print(f"  {name} {value.shape} {value.dtype}: {value.nbytes / 2**20:.0f} MiB")
    per_step = total / args.buffer_size
    print(f"buffer arrays {total / 2**30:.2f} GiB, {per_step:.1f} bytes per step: peak RSS {peak_rss_mb():.0f} MB")
    model.learn(args.learn_steps)
    print(f"after {args.learn_steps} training steps: peak RSS {peak_rss_mb():.0f} MB")


if __name__ == "__main__":
    main()

"""
Run a trained ACER agent with the RL Baselines3 Zoo; every ``rl_zoo3.enjoy`` flag works.

``python scripts/enjoy.py --env CartPole-v1 -f logs/`` (``--algo`` defaults to ``acer``; the
hyperparameters come from the agent's folder, as in the zoo). Runs from any folder. The agent is loaded
with a replay buffer of one segment per env (``sb3_acer.zoo.EvaluationACER``), not the capacity it was
trained with.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # a checkout works without installing the package

from sb3_acer.zoo import zoo_enjoy  # noqa: E402

if __name__ == "__main__":
    zoo_enjoy()

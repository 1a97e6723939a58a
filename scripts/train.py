"""
Train ACER with the RL Baselines3 Zoo; every ``rl_zoo3.train`` flag works.

``python scripts/train.py --env CartPole-v1`` (``--algo`` defaults to ``acer``; the repository's
``hyperparams/acer.yml`` is used unless ``--conf-file`` / ``-conf`` is given). Runs from any folder.

Many tuning workers may start at once on one ``--storage``; ``--save-freq`` checkpoints can be resumed with ``-i``
(see ``docs/reliability.md``).
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # a checkout works without installing the package

from sb3_acer.zoo import zoo_train  # noqa: E402

if __name__ == "__main__":
    zoo_train(conf_file=ROOT / "hyperparams" / "acer.yml")

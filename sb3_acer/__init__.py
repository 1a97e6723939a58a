import os

from sb3_acer.acer import ACER
from sb3_acer.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_acer.recurrent import CnnLstmPolicy, MlpLstmPolicy, MultiInputLstmPolicy

# Read version from file
version_file = os.path.join(os.path.dirname(__file__), "version.txt")
with open(version_file) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = [
    "ACER",
    "CnnLstmPolicy",
    "CnnPolicy",
    "MlpLstmPolicy",
    "MlpPolicy",
    "MultiInputLstmPolicy",
    "MultiInputPolicy",
    "__version__",
]

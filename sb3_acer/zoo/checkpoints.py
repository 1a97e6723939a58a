"""
Atomic ``--save-freq`` checkpoints of ACER and resuming from them (``-i <prefix>_<steps>_steps.zip``).

:class:`AtomicCheckpointCallback` writes SB3's checkpoint files (replay buffer, ``VecNormalize`` statistics, model last)
each to a temporary file renamed when complete; :func:`checkpoint_files` and :func:`latest_checkpoint` find them again.
The private helpers are the parts of the experiment manager of :func:`sb3_acer.zoo.zoo_train` that write and resume
these checkpoints (see ``docs/reliability.md``).
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stable_baselines3.common.callbacks import CheckpointCallback

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

# A checkpoint of SB3's CheckpointCallback: <prefix>_<num_timesteps>_steps.zip
_CHECKPOINT_NAME = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def _write_atomically(path: str, write: Callable[[str], None]) -> None:
    """
    ``write(temporary path)``, then move the file to ``path``: a process killed meanwhile leaves no partial ``path``.

    :param path: the file to write
    :param write: writes the file at the path it is given
    """
    temporary = f"{path}.{os.getpid()}.tmp"
    try:
        write(temporary)
        with open(temporary, "rb+") as file:
            os.fsync(file.fileno())
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
    with contextlib.suppress(OSError):  # the new name on disk too (not every filesystem can open a folder)
        folder = os.open(os.path.dirname(path) or ".", os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)


class AtomicCheckpointCallback(CheckpointCallback):
    """
    SB3's ``CheckpointCallback`` (same arguments, same file names), with each file written atomically, model last.

    The replay buffer (``<prefix>_replay_buffer_<steps>_steps.pkl``) and ``VecNormalize``
    statistics (``<prefix>_vecnormalize_<steps>_steps.pkl``) are written first and the model
    (``<prefix>_<steps>_steps.zip``) last, each to a temporary file renamed when complete: a run
    killed at any moment leaves whole files only, and a model file only once its checkpoint is
    complete. The newest ``<prefix>_<steps>_steps.zip`` is therefore always a checkpoint to
    resume from (:func:`checkpoint_files` names its other files).

    :param save_freq: save every ``save_freq`` calls (env steps of the vectorized env)
    :param save_path: folder of the checkpoints
    :param name_prefix: common prefix of the file names
    :param save_replay_buffer: save the replay buffer too
    :param save_vecnormalize: save the ``VecNormalize`` statistics too (when the env has them)
    :param verbose: 2 prints each file saved
    """

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq != 0:
            return True
        model: Any = self.model
        if self.save_replay_buffer and getattr(model, "replay_buffer", None) is not None:
            replay_buffer_path = self._checkpoint_path("replay_buffer_", extension="pkl")
            _write_atomically(replay_buffer_path, model.save_replay_buffer)
            if self.verbose >= 2:
                print(f"Saving model replay buffer checkpoint to {replay_buffer_path}")
        vec_normalize = model.get_vec_normalize_env()
        if self.save_vecnormalize and vec_normalize is not None:
            vec_normalize_path = self._checkpoint_path("vecnormalize_", extension="pkl")
            _write_atomically(vec_normalize_path, vec_normalize.save)
            if self.verbose >= 2:
                print(f"Saving model VecNormalize to {vec_normalize_path}")
        model_path = self._checkpoint_path(extension="zip")
        _write_atomically(model_path, model.save)
        if self.verbose >= 2:
            print(f"Saving model checkpoint to {model_path}")
        return True


def checkpoint_files(model_path: str | Path) -> tuple[Path, Path] | None:
    """
    The replay buffer and ``VecNormalize`` files of a checkpoint of ``CheckpointCallback``.

    :param model_path: ``<prefix>_<steps>_steps.zip``
    :return: ``(<prefix>_replay_buffer_<steps>_steps.pkl, <prefix>_vecnormalize_<steps>_steps.pkl)``
        next to it (which may not exist), or None if the name is not that of a checkpoint
    """
    path = Path(model_path)
    match = _CHECKPOINT_NAME.match(path.name)
    if match is None:
        return None
    prefix, steps = match.group("prefix"), match.group("steps")
    return (
        path.with_name(f"{prefix}_replay_buffer_{steps}_steps.pkl"),
        path.with_name(f"{prefix}_vecnormalize_{steps}_steps.pkl"),
    )


def latest_checkpoint(folder: str | Path, name_prefix: str = "rl_model") -> Path | None:
    """
    The checkpoint of ``CheckpointCallback`` with the most steps in ``folder``.

    :param folder: the callback's ``save_path`` (with the zoo: ``logs/acer/<env>_<run>/``)
    :param name_prefix: the callback's ``name_prefix`` (``rl_model`` with the zoo)
    :return: the path of its model (``<prefix>_<steps>_steps.zip``), None if there is none
    """
    found: list[tuple[int, Path]] = []
    for path in Path(folder).glob(f"{name_prefix}_*_steps.zip"):
        match = _CHECKPOINT_NAME.match(path.name)
        if match is not None and match.group("prefix") == name_prefix:
            found.append((int(match.group("steps")), path))
    return max(found)[1] if found else None


class _ContinuedTraining:
    """
    A model as rl-zoo3's ``ExperimentManager.learn`` sees it: its ``learn()`` keeps ``num_timesteps``.

    (The model itself is left as it is: an attribute set on it would be saved with it.)

    :param model: the loaded model
    """

    def __init__(self, model: BaseAlgorithm) -> None:
        self._model = model

    def learn(self, *args: Any, **kwargs: Any) -> BaseAlgorithm:
        """``model.learn(*args, reset_num_timesteps=False, **kwargs)``."""
        kwargs["reset_num_timesteps"] = False
        return self._model.learn(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)


def _atomic_checkpoints(callbacks: list[Any], save_replay_buffer: bool) -> list[Any]:
    """
    ``callbacks`` with each ``CheckpointCallback`` of the zoo (``--save-freq``) made an :class:`AtomicCheckpointCallback`.

    :param callbacks: the zoo's callbacks
    :param save_replay_buffer: the zoo's ``--save-replay-buffer``: checkpoints hold the replay buffer too
    :return: the callbacks; checkpoints also save the ``VecNormalize`` statistics
    """
    return [
        (
            AtomicCheckpointCallback(
                save_freq=callback.save_freq,
                save_path=callback.save_path,
                name_prefix=callback.name_prefix,
                save_replay_buffer=save_replay_buffer,
                save_vecnormalize=True,
                verbose=callback.verbose,
            )
            if type(callback) is CheckpointCallback
            else callback
        )
        for callback in callbacks
    ]


def _load_vec_normalize(path: Path, env: VecEnv, eval_env: bool) -> VecEnv:
    """
    ``env`` wrapped in the ``VecNormalize`` statistics saved at ``path``, as rl-zoo3 loads ``vecnormalize.pkl``.

    :param path: statistics of a checkpoint
    :param env: the env to wrap
    :param eval_env: an evaluation env: the statistics are frozen and rewards left as they are
    :return: the wrapped env
    """
    from stable_baselines3.common.vec_env import VecNormalize

    print(f"Loading VecNormalize stats of the checkpoint: {path}")
    normalized = VecNormalize.load(str(path), env)
    if eval_env:
        normalized.training = False
        normalized.norm_reward = False
    return normalized


def _load_checkpoint(manager: Any, hyperparams: dict[str, Any], env: VecEnv, replay_buffer_path: Path) -> BaseAlgorithm:
    """
    Load the checkpoint of ``-i`` with the replay buffer saved with it, as rl-zoo3's ``_load_pretrained_agent`` does.

    :param manager: the experiment manager
    :param hyperparams: the hyperparameters (``policy`` and ``policy_kwargs`` are those of the checkpoint)
    :param env: the training env
    :param replay_buffer_path: the replay buffer of the checkpoint (absent: the replay buffer starts empty)
    :return: the model
    """
    from rl_zoo3.utils import ALGOS

    print(f"Loading pretrained agent: checkpoint {manager.trained_agent}")
    overrides = {key: value for key, value in hyperparams.items() if key not in ("policy", "policy_kwargs")}
    model: Any = ALGOS[manager.algo].load(
        manager.trained_agent,
        env=env,
        seed=manager.seed,
        tensorboard_log=manager.tensorboard_log,
        verbose=manager.verbose,
        device=manager.device,
        **overrides,
    )
    if replay_buffer_path.is_file():
        print(f"Loading replay buffer of the checkpoint: {replay_buffer_path}")
        model.load_replay_buffer(replay_buffer_path, truncate_last_traj=manager.truncate_last_trajectory)
    else:
        print(f"No replay buffer was saved with the checkpoint ({replay_buffer_path.name}): it starts empty")
    return model

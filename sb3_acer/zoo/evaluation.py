"""
Evaluation-only loading of ACER: a replay buffer of one segment per env, not the capacity the model was trained with.

:func:`evaluation_buffer_size` reads the smallest replay capacity a saved model accepts from its JSON data (nothing is
unpickled), and :class:`EvaluationACER` loads with it; :func:`sb3_acer.zoo.zoo_enjoy` registers that class as ``acer``
for the length of its run.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

from sb3_acer.acer import ACER


def _saved_data(path: str | Path | io.BufferedIOBase) -> dict[str, Any]:
    """
    The JSON ``data`` of a saved SB3 model (plain values only: no object is unpickled, no parameter is read).

    :param path: the saved model (``.zip`` added where missing, as ``BaseAlgorithm.load`` does), or an open file
    :return: the saved attributes; those stored as pickles are left as their serialized form
    """
    from stable_baselines3.common.save_util import open_path

    def read(file: Any) -> dict[str, Any]:
        with zipfile.ZipFile(file) as archive:
            return dict(json.loads(archive.read("data").decode()))

    if isinstance(path, (str, Path)):
        with open_path(path, "r", verbose=0, suffix="zip") as file:
            return read(file)
    start = path.tell()
    try:
        return read(path)
    finally:
        path.seek(start)


def evaluation_buffer_size(path: str | Path | io.BufferedIOBase, env: Any = None, n_steps: int | None = None) -> int:
    """
    The smallest replay capacity a saved ACER model accepts: one segment of ``n_steps`` steps per env.

    :param path: the saved model
    :param env: the env it is loaded with (None: the saved ``n_envs``)
    :param n_steps: a load-time ``n_steps`` override (None: the saved one)
    :return: ``n_envs * n_steps`` transitions (ACER's check: ``buffer_size // n_envs >= n_steps``)
    """
    data = _saved_data(path)
    n_envs = int(getattr(env, "num_envs", 1)) if env is not None else int(data["n_envs"])
    return n_envs * int(data["n_steps"] if n_steps is None else n_steps)


class EvaluationACER(ACER):
    """
    ACER as an evaluation-only load needs it: ``load`` allocates the smallest replay buffer the model accepts.

    A model loaded to be run (``enjoy``, videos, evaluation) never replays, but ``ACER.load`` allocates the replay
    buffer the model was trained with (the ``atari`` entry's: 1M transitions, about 7 GB). rl-zoo3's ``enjoy`` loads
    with ``buffer_size=1`` only the off-policy algorithms it knows by name; :func:`zoo_enjoy` registers this class as
    ``acer`` for the length of the run. ``load`` returns a plain :class:`~sb3_acer.ACER`.
    """

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | Path | io.BufferedIOBase,
        env: Any = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> ACER:
        """
        ``ACER.load(path, ...)`` with ``buffer_size`` (unless given) the :func:`evaluation_buffer_size` of the model.

        :param path: path of the saved model (a zip file)
        :param env: the env to run the loaded model on
        :param device: device of the loaded model
        :param custom_objects: objects to use instead of the saved ones, as in SB3
        :param print_system_info: print the saving and loading systems
        :param force_reset: reset the env before the next ``learn()``
        :param kwargs: attributes to override, as for ``ACER.load``
        :return: the loaded model, an ``ACER`` with a replay buffer of one segment per env
        """
        if "buffer_size" not in kwargs:
            kwargs["buffer_size"] = evaluation_buffer_size(path, env, kwargs.get("n_steps"))
        return ACER.load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

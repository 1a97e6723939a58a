"""
RL Baselines3 Zoo integration: ACER in ``rl_zoo3``'s ``ALGOS``, an Optuna sampler and a converter.

rl-zoo3 is an optional dependency (``pip install sb3-acer[zoo]``): it is imported inside the
functions of this module only, and ``import sb3_acer`` never imports this module.

Usage (from a script of your own)::

    from sb3_acer.zoo import register_acer, zoo_train

    register_acer()  # rl_zoo3 now knows --algo acer
    zoo_train(["--env", "CartPole-v1", "-n", "20000"], conf_file="hyperparams/acer.yml")

or from the command line: ``python -m sb3_acer.zoo train --env CartPole-v1`` and
``python -m sb3_acer.zoo enjoy --env CartPole-v1 -f logs/``; the repository's ``scripts/train.py``
and ``scripts/enjoy.py`` do the same. :func:`experiment_manager` builds the zoo's experiment manager of
a ``scripts/train.py`` command line without running it (``scripts/benchmark.py`` trains its models so).

:func:`register_acer` uses rl-zoo3's registries only. :func:`zoo_train` runs rl-zoo3's ``train()``
with a subclass of its ``ExperimentManager`` (:func:`acer_experiment_manager_class`) that draws
``n_envs`` for each tuning trial (rl-zoo3's sampler interface receives ``n_envs`` but cannot change
it) and makes the zoo safe to run as many workers at once and to kill and resume (see
``docs/reliability.md``): before tuning with ``--storage``, :func:`prepare_study` creates the
storage and the study once (workers that start together no longer race to create the schema);
``--save-freq`` checkpoints of ACER are written atomically, with the replay buffer (with
``--save-replay-buffer``) and the ``VecNormalize`` statistics (:class:`AtomicCheckpointCallback`);
and ``-i`` given such a checkpoint loads its replay buffer and statistics and continues its
``num_timesteps``. :func:`zoo_enjoy` loads the agent with a replay buffer of one segment per env
(:class:`EvaluationACER`). Where rl-zoo3 has no extension point for this, the workaround is one
function written against rl-zoo3 2.9.2 (see :func:`rl_zoo3_assumptions_broken`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import os
import random
import re
import sys
import threading
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast

from stable_baselines3.common.callbacks import CheckpointCallback

from sb3_acer.acer import ACER

if TYPE_CHECKING:  # pragma: no cover
    import optuna
    from rl_zoo3.exp_manager import ExperimentManager
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

#: Name of the algorithm in the zoo (``--algo acer``, ``hyperparams/acer.yml``, ``logs/acer/``)
ALGO_NAME = "acer"

#: Hidden layers of the policy and critic MLPs, by the name the sampler draws
NET_ARCHS: dict[str, list[int]] = {
    "tiny": [64],
    "small": [64, 64],
    "medium": [256, 256],
    "big": [400, 300],
}

#: Activation functions (names in ``torch.nn``), by the name the sampler draws
ACTIVATION_FNS: dict[str, str] = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}

#: Numbers of parallel envs drawn for a trial when tuning through :func:`zoo_train` (see ``register_acer(sample_n_envs)``)
N_ENVS_CHOICES: tuple[int, ...] = (1, 2, 4, 8, 16)

#: Packages imported (when installed) if ``--env`` is not registered, as ``--gym-packages`` would
OPTIONAL_ENV_PACKAGES: tuple[str, ...] = ("gymnasium_robotics",)

#: The repository's hyperparameter file (present in a source checkout, e.g. an editable install)
DEFAULT_CONFIG_FILE = Path(__file__).resolve().parent.parent / "hyperparams" / f"{ALGO_NAME}.yml"

# Per-thread defaults of the trial being sampled (the zoo runs ``--n-jobs`` trials in threads)
_trial_context = threading.local()

_manager_class: type[ExperimentManager] | None = None

#: Attempts at creating or opening a study storage (the last error is raised after them)
STORAGE_ATTEMPTS = 10

#: Seconds a worker waits for the lock on a sqlite storage that another worker is creating
STORAGE_LOCK_TIMEOUT = 600.0

# Key of the PostgreSQL advisory lock held while a worker creates the storage (any fixed 64-bit number)
_POSTGRESQL_LOCK_KEY = 0x5B3ACE4

# A checkpoint of SB3's CheckpointCallback: <prefix>_<num_timesteps>_steps.zip
_CHECKPOINT_NAME = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


# ---------------------------------------------------------------------------------- sampling


def suggest_n_envs(trial: optuna.Trial) -> int:
    """
    Draw the number of parallel envs of a trial (Optuna returns the same value on repeated calls).

    :param trial: the Optuna trial
    :return: the number of envs
    """
    return int(trial.suggest_categorical("n_envs", list(N_ENVS_CHOICES)))


def sample_acer_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for ACER hyperparameters, with rl-zoo3's sampler signature.

    Draws the learning rate, trajectory length ``n_steps``, replayed batch size (segments),
    replay ratio, replay capacity, truncation constant ``c``, trust-region radius ``delta``,
    average-network decay ``alpha``, entropy and Q coefficients, discount, network size and
    activation, (Box actions, ``n_actions > 0``) the initial log-std, and (LSTM policies, in the manager of
    :func:`zoo_train`) ``lstm_hidden_size``. ``n_envs`` is drawn by the
    experiment manager that :func:`zoo_train` runs (see :func:`suggest_n_envs`); here it is given.

    Sampled ``policy_kwargs`` are merged into the ``policy_kwargs`` of the YAML entry when the
    trial runs in the manager of :func:`zoo_train` (so ``learn_std``,
    ``advantage_net_arch``, an optimizer choice... are kept); with rl-zoo3's own manager they
    replace them.

    :param trial: the Optuna trial
    :param n_actions: number of action dimensions for Box actions, 0 otherwise (set by the zoo)
    :param n_envs: number of parallel envs of the trial
    :param additional_args: zoo extras (HER settings), unused
    :return: keyword arguments of the ACER constructor
    """
    sampled: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "n_steps": trial.suggest_categorical("n_steps", [5, 10, 20, 40]),
        "batch_size": trial.suggest_categorical("batch_size", [8, 16, 32, 64]),
        "replay_ratio": trial.suggest_categorical("replay_ratio", [0, 1, 2, 4, 8]),
        # total over the envs; the smallest still holds 5000 // 16 = 312 >= 40 steps per env
        "buffer_size": trial.suggest_categorical("buffer_size", [5_000, 10_000, 20_000, 50_000, 100_000, 200_000]),
        "truncation_clip": trial.suggest_categorical("truncation_clip", [1.0, 2.0, 5.0, 10.0, 20.0]),
        "trust_region_delta": trial.suggest_float("trust_region_delta", 0.05, 5.0, log=True),
        "one_minus_average_decay": trial.suggest_float("one_minus_average_decay", 1e-3, 0.1, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-6, 0.1, log=True),
        "q_coef": trial.suggest_float("q_coef", 0.1, 1.0),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-4, 0.1, log=True),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
        "activation_fn": trial.suggest_categorical("activation_fn", ["tanh", "relu"]),
    }
    if n_actions > 0:
        sampled["log_std_init"] = trial.suggest_float("log_std_init", -3.0, 0.5)
    if _is_recurrent(getattr(_trial_context, "policy", None)):
        sampled["lstm_hidden_size"] = trial.suggest_categorical("lstm_hidden_size", [16, 32, 64, 128, 256])

    hyperparams = convert_acer_params(sampled)
    # Display the true values in the study
    for key in ("gamma", "average_decay"):
        trial.set_user_attr(key, hyperparams[key])

    base_policy_kwargs = getattr(_trial_context, "policy_kwargs", None)
    if isinstance(base_policy_kwargs, dict):
        hyperparams["policy_kwargs"] = {**base_policy_kwargs, **hyperparams["policy_kwargs"]}
    return hyperparams


def _is_recurrent(policy: Any) -> bool:
    """Whether a YAML entry's ``policy`` (a name or a class) is one of ACER's LSTM policies."""
    from sb3_acer.recurrent import ACERLstmPolicy

    if isinstance(policy, str):
        from sb3_acer import ACER

        policy = ACER.policy_aliases.get(policy)
    return isinstance(policy, type) and issubclass(policy, ACERLstmPolicy)


def convert_acer_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Convert sampled values (``trial.params``) into ACER hyperparameters, as rl-zoo3's converters do.

    ``one_minus_gamma`` and ``one_minus_average_decay`` become ``gamma`` and ``average_decay``;
    ``net_arch`` (a name of :data:`NET_ARCHS`), ``activation_fn`` (a name of
    :data:`ACTIVATION_FNS`), ``log_std_init`` and ``lstm_hidden_size`` go into ``policy_kwargs``; every other key
    (``n_envs`` included, which the zoo reads from the hyperparameters) is kept as is.

    :param sampled_params: the sampled values
    :return: hyperparameters (constructor keyword arguments, and ``n_envs`` when it was sampled)
    """
    from torch import nn

    hyperparams = dict(sampled_params)
    policy_kwargs: dict[str, Any] = dict(hyperparams.pop("policy_kwargs", None) or {})
    if "one_minus_gamma" in hyperparams:
        hyperparams["gamma"] = 1.0 - hyperparams.pop("one_minus_gamma")
    if "one_minus_average_decay" in hyperparams:
        hyperparams["average_decay"] = 1.0 - hyperparams.pop("one_minus_average_decay")
    if "net_arch" in hyperparams:
        layers = NET_ARCHS[hyperparams.pop("net_arch")]
        policy_kwargs["net_arch"] = dict(pi=list(layers), vf=list(layers))
    if "activation_fn" in hyperparams:
        policy_kwargs["activation_fn"] = getattr(nn, ACTIVATION_FNS[hyperparams.pop("activation_fn")])
    if "log_std_init" in hyperparams:
        policy_kwargs["log_std_init"] = hyperparams.pop("log_std_init")
    if "lstm_hidden_size" in hyperparams:
        policy_kwargs["lstm_hidden_size"] = hyperparams.pop("lstm_hidden_size")
    if policy_kwargs:
        hyperparams["policy_kwargs"] = policy_kwargs
    return hyperparams


# ---------------------------------------------------------------------------------- tuning storage


def _sqlite_database(storage: str) -> Path | None:
    """The database file of a sqlite URL (None for other URLs, in-memory databases and journal files)."""
    if storage.endswith(".log") or not storage.startswith("sqlite"):
        return None
    from sqlalchemy.engine import make_url

    database = make_url(storage).database
    if not database or database == ":memory:" or database.startswith("file:"):
        return None
    return Path(database)


def _is_postgresql(storage: str) -> bool:
    return storage.startswith(("postgresql", "postgres:"))


@contextlib.contextmanager
def _storage_creation_lock(storage: str, timeout: float) -> Iterator[None]:
    """
    Hold the lock under which one worker at a time creates the storage.

    sqlite: a file lock next to the database (``study.db.lock``); PostgreSQL: an advisory lock of
    the server (released by the server if the worker dies); journal files: none (Optuna's journal
    appends under its own lock, which also works on network filesystems, and has no schema).
    """
    database = _sqlite_database(storage)
    if database is not None:
        from filelock import FileLock

        database.parent.mkdir(parents=True, exist_ok=True)
        with FileLock(f"{database}.lock", timeout=timeout):
            yield
    elif _is_postgresql(storage):
        import sqlalchemy

        engine = sqlalchemy.create_engine(storage, poolclass=sqlalchemy.pool.NullPool)
        try:
            with engine.connect() as connection:
                connection.execute(sqlalchemy.text(f"SELECT pg_advisory_lock({_POSTGRESQL_LOCK_KEY})"))
                try:
                    yield
                finally:
                    connection.execute(sqlalchemy.text(f"SELECT pg_advisory_unlock({_POSTGRESQL_LOCK_KEY})"))
        finally:
            engine.dispose()
    else:
        yield


def _open_storage(storage: str) -> Any:
    """The Optuna storage of a zoo ``--storage`` value, as rl-zoo3 opens it (``*.log``: a journal file)."""
    import optuna

    if storage.endswith(".log"):
        from optuna.storages.journal import JournalFileBackend

        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(storage))
    return optuna.storages.RDBStorage(storage)


def _transient_storage_errors() -> tuple[type[BaseException], ...]:
    """Errors of a storage that another worker is creating at the same time (worth another attempt)."""
    import optuna

    errors: tuple[type[BaseException], ...] = (optuna.exceptions.StorageInternalError,)
    try:
        from sqlalchemy.exc import DBAPIError
    except ImportError:  # pragma: no cover (optuna needs sqlalchemy)
        return errors
    return (*errors, DBAPIError)


def prepare_study(
    storage: str,
    study_name: str | None,
    direction: Literal["minimize", "maximize"] = "maximize",
    attempts: int = STORAGE_ATTEMPTS,
    lock_timeout: float = STORAGE_LOCK_TIMEOUT,
) -> None:
    """
    Create (or open) a tuning storage and its study, safely when many workers start at once.

    Workers started together on a fresh storage race to create its schema; Optuna then fails in
    some of them (sqlite: ``table alembic_version already exists``, ``UNIQUE constraint failed:
    alembic_version.version_num``; PostgreSQL: ``duplicate key value violates unique constraint
    "pg_type_typname_nsp_index"``). Here one worker at a time creates the storage and the study
    (see :func:`_storage_creation_lock`), and a creation that fails with a database error is tried
    again (up to ``attempts`` times, after random waits that grow to about 5 s), so that the zoo
    then only opens them. ``--storage`` values are those of rl-zoo3: a SQLAlchemy URL (sqlite,
    PostgreSQL, MySQL: retries only) or a journal file (a path ending in ``.log``).

    :param storage: the zoo's ``--storage``
    :param study_name: the zoo's ``--study-name`` (None: only the storage is created, the zoo
        then creates a study of its own)
    :param direction: direction of the study (the zoo maximises the evaluation reward)
    :param attempts: number of attempts before the last error is raised
    :param lock_timeout: seconds to wait for the file lock of a sqlite storage (PostgreSQL's advisory lock waits
        as long as the worker that holds it)
    """
    import optuna

    transient = _transient_storage_errors()
    for attempt in range(attempts):
        try:
            with _storage_creation_lock(storage, lock_timeout):
                opened = _open_storage(storage)
                if study_name is not None:
                    optuna.create_study(storage=opened, study_name=study_name, direction=direction, load_if_exists=True)
            return
        except transient as error:
            if attempt == attempts - 1:
                raise
            wait = min(0.2 * 2**attempt, 5.0) * random.uniform(0.5, 1.5)
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            print(f"Creating the study storage failed ({first_line}); trying again in {wait:.1f} s", file=sys.stderr)
            time.sleep(wait)


# ---------------------------------------------------------------------------------- checkpoints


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


def _continues_acer(manager: Any) -> bool:
    """Whether the zoo's experiment manager continues the training of an ACER agent (``-i``)."""
    return bool(manager.algo == ALGO_NAME and manager.continue_training)


def _resumed_checkpoint(manager: Any) -> tuple[Path, Path] | None:
    """The replay buffer and statistics files of ``-i`` when it is an ACER checkpoint (see :func:`checkpoint_files`)."""
    return checkpoint_files(manager.trained_agent) if _continues_acer(manager) else None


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


# ---------------------------------------------------------------------------------- evaluation-only loading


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


@contextlib.contextmanager
def _registered(name: str, algo_class: type[BaseAlgorithm]) -> Iterator[None]:
    """``rl_zoo3.utils.ALGOS[name]`` is ``algo_class`` for the length of the block (then what it was before)."""
    from rl_zoo3.utils import ALGOS

    previous = ALGOS.get(name)
    ALGOS[name] = algo_class
    try:
        yield
    finally:
        if previous is None:
            del ALGOS[name]
        else:
            ALGOS[name] = previous


# ---------------------------------------------------------------------------------- registration


if TYPE_CHECKING:  # pragma: no cover
    _ManagerBase = ExperimentManager
else:
    _ManagerBase = object


class _ReliableExperimentManager(_ManagerBase):
    """
    Parts of :func:`acer_experiment_manager_class`'s class for many workers and for resuming (a mixin of rl-zoo3's
    manager, overriding its methods).

    Tuning with ``--storage`` (any algorithm) first creates the storage and study with :func:`prepare_study`.
    For ACER: ``--save-freq`` writes :class:`AtomicCheckpointCallback` checkpoints; ``-i`` with a checkpoint
    loads its replay buffer and ``VecNormalize`` statistics; and ``-i`` keeps ``num_timesteps``.
    """

    def hyperparameters_optimization(self) -> None:
        if self.storage is not None:
            prepare_study(self.storage, self.study_name)
        super().hyperparameters_optimization()

    # ------------------------------------------------------------ checkpoints and resuming

    def create_callbacks(self) -> None:
        super().create_callbacks()
        if self.algo == ALGO_NAME:
            self.callbacks = _atomic_checkpoints(self.callbacks, self.save_replay_buffer)

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        checkpoint = _resumed_checkpoint(self)
        if checkpoint is None or not checkpoint[1].is_file():
            return super()._maybe_normalize(env, eval_env)
        return _load_vec_normalize(checkpoint[1], env, eval_env)

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        checkpoint = _resumed_checkpoint(self)
        if checkpoint is None:
            return super()._load_pretrained_agent(hyperparams, env)
        # rl-zoo3's loader would take the folder's replay_buffer.pkl (saved at the end of a run), not the checkpoint's
        return _load_checkpoint(self, hyperparams, env, checkpoint[0])

    def learn(self, model: BaseAlgorithm) -> None:
        if not _continues_acer(self):
            super().learn(model)
            return
        # rl-zoo3 calls model.learn(n) (reset_num_timesteps=True): num_timesteps (schedules, logs, checkpoints) would restart
        super().learn(cast("BaseAlgorithm", _ContinuedTraining(model)))


def register_acer(sample_n_envs: bool | None = None) -> None:
    """
    Make rl-zoo3 know ``--algo acer``, through its registries only; calling it again changes nothing.

    Adds ACER to ``rl_zoo3.utils.ALGOS`` (the dict that ``rl_zoo3.train``, ``enjoy``, ``exp_manager``,
    ``record_video``... import), :func:`sample_acer_params` to ``HYPERPARAMS_SAMPLER`` and :func:`convert_acer_params`
    to ``HYPERPARAMS_CONVERTER``. ``rl_zoo3.train.train()`` called after it trains and tunes ACER with rl-zoo3's own
    manager; :func:`zoo_train` (``scripts/train.py``) runs it with :func:`acer_experiment_manager_class`'s, which also
    draws ``n_envs`` per trial, creates tuning storages safely and writes and resumes atomic checkpoints.

    :param sample_n_envs: Whether tuning through :func:`zoo_train` draws ``n_envs`` from :data:`N_ENVS_CHOICES` for
        each trial (False: the YAML's ``n_envs`` is kept; None, the default: as set before, initially True)
    """
    from rl_zoo3 import hyperparams_opt
    from rl_zoo3.utils import ALGOS

    ALGOS[ALGO_NAME] = ACER
    hyperparams_opt.HYPERPARAMS_SAMPLER[ALGO_NAME] = sample_acer_params
    hyperparams_opt.HYPERPARAMS_CONVERTER[ALGO_NAME] = convert_acer_params  # its loader of a study's trial (--trial-id)
    if sample_n_envs is not None:
        acer_experiment_manager_class().sample_n_envs = sample_n_envs  # type: ignore[attr-defined]


def acer_experiment_manager_class() -> type[ExperimentManager]:
    """
    The subclass of rl-zoo3's ``ExperimentManager`` that :func:`zoo_train` (``scripts/train.py``) runs.

    For every algorithm, tuning with ``--storage`` first creates the storage and the study with
    :func:`prepare_study`. For ACER, ``--save-freq`` checkpoints are written by :class:`AtomicCheckpointCallback`
    (with the replay buffer when ``--save-replay-buffer`` is given, and the ``VecNormalize`` statistics),
    ``-i <prefix>_<steps>_steps.zip`` loads the replay buffer and statistics of that checkpoint (not the
    ``replay_buffer.pkl`` and ``vecnormalize.pkl`` of the end of a run), a continued training (``-i``) keeps
    ``num_timesteps`` (``-n`` steps are added to those of the loaded agent), and tuning draws ``n_envs`` for each
    trial (:func:`_with_n_envs_drawn_per_trial`). Other algorithms train as with rl-zoo3's own manager.

    :return: the class (created once, on first use)
    """
    global _manager_class
    if _manager_class is None:
        from rl_zoo3.exp_manager import ExperimentManager

        reliable = type("ReliableExperimentManager", (_ReliableExperimentManager, ExperimentManager), {})
        _manager_class = _with_n_envs_drawn_per_trial(reliable)
    return _manager_class


# ---------------------------------------------------------------------------------- rl-zoo3 internals
#
# rl-zoo3's extension points are its registries (ALGOS, HYPERPARAMS_SAMPLER, HYPERPARAMS_CONVERTER) and the methods of
# ExperimentManager, which a subclass overrides. Two things this module needs have none; each is one function below,
# written against rl-zoo3 RL_ZOO3_CHECKED_VERSION. rl_zoo3_assumptions_broken() lists what they assume that no longer
# holds: tests/test_zoo.py asserts it is empty (and tests the behaviour of both), and each workaround refuses to run
# (RuntimeError naming both versions) where its assumptions are broken.

#: The rl-zoo3 release the workarounds below were written against
RL_ZOO3_CHECKED_VERSION = "2.9.2"


def rl_zoo3_assumptions_broken() -> list[str]:
    """
    What :func:`_rl_zoo3_train_with_manager` and :func:`_with_n_envs_drawn_per_trial` assume of rl-zoo3 and no longer
    holds in the installed release.

    :return: one line per broken assumption (empty: all hold)
    """
    import rl_zoo3.train
    from rl_zoo3.exp_manager import ExperimentManager

    def names(function: Any) -> tuple[str, ...]:
        """Global and attribute names that a function's own code reads (not those of nested functions)."""
        return tuple(function.__code__.co_names)

    broken = []
    if "ExperimentManager" not in names(rl_zoo3.train.train):
        broken.append("_rl_zoo3_train_with_manager: rl_zoo3.train.train() does not look up ExperimentManager globally")
    if "setup_experiment" not in names(rl_zoo3.train.train):
        broken.append("experiment_manager: rl_zoo3.train.train() does not call the manager's setup_experiment()")
    if "n_envs" not in names(ExperimentManager.__init__):
        broken.append("_with_n_envs_drawn_per_trial: ExperimentManager.__init__ does not set self.n_envs")
    for name in ("n_envs", "HYPERPARAMS_SAMPLER", "create_envs", "_hyperparams"):
        if name not in names(ExperimentManager.objective):
            broken.append(f"_with_n_envs_drawn_per_trial: ExperimentManager.objective no longer reads {name}")
    return broken


def _check_rl_zoo3(*workarounds: str) -> None:
    """
    Raise if the installed rl-zoo3 breaks an assumption of these workarounds (see :func:`rl_zoo3_assumptions_broken`).

    :param workarounds: names of the functions that rely on the assumptions
    """
    broken = [line for line in rl_zoo3_assumptions_broken() if line.split(":", 1)[0] in workarounds]
    if broken:
        import rl_zoo3

        raise RuntimeError(
            f"sb3_acer.zoo works around internals of rl-zoo3 {RL_ZOO3_CHECKED_VERSION} that rl-zoo3 "
            f"{rl_zoo3.__version__} changed: {'; '.join(broken)}"
        )


@contextlib.contextmanager
def _rl_zoo3_train_with_manager(manager_class: type[ExperimentManager]) -> Iterator[None]:
    """
    ``rl_zoo3.train.train()`` builds its experiment manager from ``manager_class`` for the length of the block.

    Workaround for rl-zoo3 2.9.2: ``train()`` parses the command line and constructs the ``ExperimentManager`` that
    ``rl_zoo3/train.py`` imported into its module globals, and takes no argument, option or registry entry for
    another class. That global is replaced here for one ``train()`` call and restored after it.

    :param manager_class: a subclass of rl-zoo3's ``ExperimentManager``
    """
    import rl_zoo3.train

    _check_rl_zoo3("_rl_zoo3_train_with_manager", "experiment_manager")
    original = rl_zoo3.train.ExperimentManager  # type: ignore[attr-defined]
    rl_zoo3.train.ExperimentManager = manager_class  # type: ignore[attr-defined, misc]
    try:
        yield
    finally:
        rl_zoo3.train.ExperimentManager = original  # type: ignore[attr-defined, misc]


def _with_n_envs_drawn_per_trial(base: type[ExperimentManager]) -> type[ExperimentManager]:
    """
    A subclass of ``base`` whose trials (``--algo acer -optimize``) also draw ``n_envs``.

    Workaround for rl-zoo3 2.9.2, where a sampler receives ``n_envs`` but cannot change it:
    ``ExperimentManager.objective`` reads ``self.n_envs`` (set from the YAML by ``__init__`` and
    ``_preprocess_hyperparams``), passes it to the sampler, creates the trial's envs with it and divides the
    evaluation frequency by it, and the ``--n-jobs`` trials run in threads that share the manager. Here ``n_envs`` is
    a property that returns, in the thread of a trial, the value drawn for it (:func:`suggest_n_envs`), and the
    YAML's value elsewhere. The same objective replaces the YAML's ``policy_kwargs`` by the sampled ones; it hands
    them to :func:`sample_acer_params` (in a thread-local) to be merged instead.

    :param base: rl-zoo3's ``ExperimentManager`` or a subclass
    :return: the subclass (``sample_n_envs``: whether trials draw ``n_envs``)
    """

    class ACERExperimentManager(base):  # type: ignore[valid-type, misc]
        """rl-zoo3's ``ExperimentManager``; tuning ``--algo acer`` also draws ``n_envs``."""

        sample_n_envs: bool = True

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self._trial_state = threading.local()
            self._n_envs = 1
            super().__init__(*args, **kwargs)

        @property
        def n_envs(self) -> int:
            trial_n_envs = getattr(self._trial_state, "n_envs", None)
            return self._n_envs if trial_n_envs is None else trial_n_envs

        @n_envs.setter
        def n_envs(self, value: int) -> None:
            self._n_envs = value

        def objective(self, trial: optuna.Trial) -> float:
            if self.algo != ALGO_NAME:
                return super().objective(trial)
            _check_rl_zoo3("_with_n_envs_drawn_per_trial")
            if self.sample_n_envs:
                self._trial_state.n_envs = suggest_n_envs(trial)
            _trial_context.policy_kwargs = self._hyperparams.get("policy_kwargs")
            _trial_context.policy = self._hyperparams.get("policy")
            try:
                return super().objective(trial)
            finally:
                self._trial_state.n_envs = None
                _trial_context.policy_kwargs = None
                _trial_context.policy = None

    ACERExperimentManager.__qualname__ = ACERExperimentManager.__name__
    return ACERExperimentManager


# ---------------------------------------------------------------------------------- entry points


def _given(args: Sequence[str], long: str, short: str | None = None) -> bool:
    """Whether the option ``long`` (or an abbreviation argparse accepts, or ``short``) is in ``args``."""
    for token in args:
        if token == "--":
            break
        name = token.split("=", 1)[0]
        if name == short or (len(name) > 2 and name.startswith("--") and long.startswith(name)):
            return True
    return False


def _preparse(args: Sequence[str]) -> argparse.Namespace:
    """``--algo`` and ``--env`` of a zoo command line (everything else is left to the zoo)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default=ALGO_NAME)
    parser.add_argument("--env", default=None)
    namespace, _ = parser.parse_known_args(list(args))
    return namespace


def _import_env_packages(env_id: str | None) -> None:
    """Import the installed :data:`OPTIONAL_ENV_PACKAGES` when ``env_id`` is not registered yet."""
    import gymnasium as gym
    import rl_zoo3.import_envs  # noqa: F401 (the zoo's own registrations: Atari, NoVel envs...)

    for package in OPTIONAL_ENV_PACKAGES:
        if env_id is None or env_id in gym.envs.registry:
            return
        try:
            module = importlib.import_module(package)
        except ImportError:
            continue
        gym.register_envs(module)


def _zoo_args(args: Sequence[str], conf_file: str | Path | None, with_conf: bool) -> list[str]:
    """The command line with ``--algo acer`` and ``--conf-file conf_file`` added where not given."""
    result = list(args)
    if not _given(result, "--algo"):
        result = ["--algo", ALGO_NAME, *result]
    if with_conf and conf_file is not None and _preparse(result).algo == ALGO_NAME:
        if not _given(result, "--conf-file", "-conf"):
            result = ["--conf-file", str(conf_file), *result]
    return result


def _run(entry: Any, prog: str, args: list[str]) -> None:
    saved_argv = sys.argv
    sys.argv = [prog, *args]
    try:
        entry()
    finally:
        sys.argv = saved_argv


def _run_train(argv: Sequence[str] | None, conf_file: str | Path | None, manager_class: type[ExperimentManager]) -> None:
    """``rl_zoo3.train.train()`` on the zoo command line of :func:`zoo_train`, with ``manager_class`` as its manager."""
    register_acer()
    if conf_file is None and DEFAULT_CONFIG_FILE.is_file():
        conf_file = DEFAULT_CONFIG_FILE
    args = _zoo_args(sys.argv[1:] if argv is None else argv, conf_file, True)
    _import_env_packages(_preparse(args).env)
    import rl_zoo3.train

    with _rl_zoo3_train_with_manager(manager_class):
        _run(rl_zoo3.train.train, sys.argv[0], args)


def zoo_train(argv: Sequence[str] | None = None, conf_file: str | Path | None = None) -> None:
    """
    Register ACER and run ``rl_zoo3.train.train()`` on ``argv``: every zoo flag works.

    ``--algo`` defaults to ``acer``, and for ACER ``--conf-file conf_file`` is added unless
    ``--conf-file`` / ``-conf`` is given. Environment packages of :data:`OPTIONAL_ENV_PACKAGES`
    are imported when ``--env`` needs them (as ``--gym-packages`` would). The zoo runs the experiment
    with :func:`acer_experiment_manager_class`'s manager.

    :param argv: the zoo's command line without the program name (default: ``sys.argv[1:]``)
    :param conf_file: default hyperparameter file of ACER (None: :data:`DEFAULT_CONFIG_FILE` where it
        exists, else the zoo's own default, ``rl_zoo3/hyperparams/acer.yml``)
    """
    _run_train(argv, conf_file, acer_experiment_manager_class())


class _ManagerArguments(Exception):
    """Raised instead of constructing the experiment manager: the arguments ``rl_zoo3.train.train()`` gave it."""

    def __init__(self, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
        super().__init__("experiment manager arguments")
        self.manager_args = args
        self.manager_kwargs = kwargs


def experiment_manager(argv: Sequence[str], conf_file: str | Path | None = None) -> ExperimentManager:
    """
    The experiment manager that ``scripts/train.py argv`` (:func:`zoo_train`) trains with, built but not run.

    The command line goes through the same route as in :func:`zoo_train` (ACER registered, ``--algo`` and
    ``--conf-file`` defaults, env packages, rl-zoo3's own parser and its defaults, the seeding of ``train()``); the
    manager is the same class with the same arguments. ``setup_experiment()`` then returns the model that command
    trains (and creates its run folder under ``-f``), and ``learn(model)`` trains it as the command does:
    ``scripts/benchmark.py`` builds its models so.

    :param argv: the zoo's command line without the program name, e.g. ``["--env", "CartPole-v1", "-n", "20000"]``
    :param conf_file: default hyperparameter file of ACER, as for :func:`zoo_train`
    :return: the manager (:func:`acer_experiment_manager_class`)
    :raises SystemExit: where the zoo's parser refuses the command line
    """
    manager_class = acer_experiment_manager_class()

    class ArgumentsOnly(manager_class):  # type: ignore[valid-type, misc]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            raise _ManagerArguments(args, kwargs)

    try:
        _run_train(argv, conf_file, ArgumentsOnly)
    except _ManagerArguments as given:
        return manager_class(*given.manager_args, **given.manager_kwargs)
    raise RuntimeError("rl_zoo3.train.train() returned without building its experiment manager")


def zoo_enjoy(argv: Sequence[str] | None = None) -> None:
    """
    Register ACER and run ``rl_zoo3.enjoy.enjoy()`` on ``argv`` (``--algo`` defaults to ``acer``).

    The hyperparameters come from the trained agent's folder (``config.yml``), as in the zoo. The agent is loaded by
    :class:`EvaluationACER`: its replay buffer holds one segment per env, not the capacity it was trained with.

    :param argv: the zoo's command line without the program name (default: ``sys.argv[1:]``)
    """
    register_acer()
    args = _zoo_args(sys.argv[1:] if argv is None else argv, None, False)
    _import_env_packages(_preparse(args).env)
    try:
        import rl_zoo3.enjoy
    except ImportError as error:  # rl_zoo3.enjoy imports rl_zoo3.load_from_hub, which needs requests
        raise ImportError(f"rl_zoo3.enjoy cannot be imported ({error}): pip install 'sb3-acer[zoo]'") from error

    with _registered(ALGO_NAME, EvaluationACER):
        _run(rl_zoo3.enjoy.enjoy, sys.argv[0], args)


def main(argv: Sequence[str] | None = None) -> None:
    """
    ``python -m sb3_acer.zoo {train,enjoy} [zoo arguments]``.

    :param argv: command line without the program name (default: ``sys.argv[1:]``)
    """
    args = list(sys.argv[1:] if argv is None else argv)
    commands = {"train": zoo_train, "enjoy": zoo_enjoy}
    if not args or args[0] not in commands:
        print("usage: python -m sb3_acer.zoo {train,enjoy} [rl-zoo3 arguments, see train --help]", file=sys.stderr)
        raise SystemExit(2)
    commands[args[0]](args[1:])


if __name__ == "__main__":
    main()

"""
ACER in rl-zoo3: the registration (:func:`register_acer`) and the experiment manager of :func:`sb3_acer.zoo.zoo_train`.

:func:`register_acer` uses rl-zoo3's registries only. :func:`acer_experiment_manager_class` is a subclass of rl-zoo3's
``ExperimentManager`` that creates tuning storages safely (:func:`~sb3_acer.zoo.storage.prepare_study`), writes and
resumes atomic checkpoints (:mod:`sb3_acer.zoo.checkpoints`) and draws ``n_envs`` for each tuning trial. Where rl-zoo3
has no extension point for this, the workaround is one function of the "rl-zoo3 internals" section below, written
against rl-zoo3 2.9.2 and checked by :func:`rl_zoo3_assumptions_broken`. rl-zoo3 is imported inside the functions only.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from sb3_acer.acer import ACER
from sb3_acer.zoo.checkpoints import (
    _atomic_checkpoints,
    _ContinuedTraining,
    _load_checkpoint,
    _load_vec_normalize,
    checkpoint_files,
)
from sb3_acer.zoo.sampler import _trial_context, convert_acer_params, sample_acer_params, suggest_n_envs
from sb3_acer.zoo.storage import prepare_study

if TYPE_CHECKING:  # pragma: no cover
    import optuna
    from rl_zoo3.exp_manager import ExperimentManager
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

#: Name of the algorithm in the zoo (``--algo acer``, ``hyperparams/acer.yml``, ``logs/acer/``)
ALGO_NAME = "acer"

# The class of acer_experiment_manager_class() (created on first use)
_manager_class: type[ExperimentManager] | None = None


# ---------------------------------------------------------------------------------- registration and the manager


if TYPE_CHECKING:  # pragma: no cover
    _ManagerBase = ExperimentManager
else:
    _ManagerBase = object


def _continues_acer(manager: Any) -> bool:
    """Whether the zoo's experiment manager continues the training of an ACER agent (``-i``)."""
    return bool(manager.algo == ALGO_NAME and manager.continue_training)


def _resumed_checkpoint(manager: Any) -> tuple[Path, Path] | None:
    """The replay buffer and statistics files of ``-i`` when it is an ACER checkpoint (see :func:`checkpoint_files`)."""
    return checkpoint_files(manager.trained_agent) if _continues_acer(manager) else None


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

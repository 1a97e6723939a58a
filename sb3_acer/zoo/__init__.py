"""
RL Baselines3 Zoo integration: ACER in ``rl_zoo3``'s ``ALGOS``, an Optuna sampler and a converter.

rl-zoo3 is an optional dependency (``pip install sb3-acer[zoo]``): it is imported inside the
functions of this package only, and ``import sb3_acer`` never imports this package.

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

The package's modules, each re-exported here:

- :mod:`sb3_acer.zoo.sampler`: the Optuna sampler and converter (:func:`sample_acer_params`, :func:`convert_acer_params`)
- :mod:`sb3_acer.zoo.storage`: tuning storages for many workers (:func:`prepare_study`)
- :mod:`sb3_acer.zoo.checkpoints`: atomic checkpoints and resuming (:class:`AtomicCheckpointCallback`)
- :mod:`sb3_acer.zoo.evaluation`: evaluation-only loading (:class:`EvaluationACER`)
- :mod:`sb3_acer.zoo.manager`: the registration, the experiment manager and the workarounds of rl-zoo3 internals
- :mod:`sb3_acer.zoo.cli`: the entry points (:func:`zoo_train`, :func:`zoo_enjoy`, :func:`experiment_manager`,
  :func:`main`)
"""

from sb3_acer.zoo.checkpoints import AtomicCheckpointCallback, checkpoint_files, latest_checkpoint
from sb3_acer.zoo.cli import DEFAULT_CONFIG_FILE, OPTIONAL_ENV_PACKAGES, experiment_manager, main, zoo_enjoy, zoo_train
from sb3_acer.zoo.evaluation import EvaluationACER, evaluation_buffer_size
from sb3_acer.zoo.manager import (
    ALGO_NAME,
    RL_ZOO3_CHECKED_VERSION,
    acer_experiment_manager_class,
    register_acer,
    rl_zoo3_assumptions_broken,
)
from sb3_acer.zoo.sampler import (
    ACTIVATION_FNS,
    N_ENVS_CHOICES,
    NET_ARCHS,
    convert_acer_params,
    sample_acer_params,
    suggest_n_envs,
)
from sb3_acer.zoo.storage import STORAGE_ATTEMPTS, STORAGE_LOCK_TIMEOUT, prepare_study

__all__ = [
    "ACTIVATION_FNS",
    "ALGO_NAME",
    "DEFAULT_CONFIG_FILE",
    "NET_ARCHS",
    "N_ENVS_CHOICES",
    "OPTIONAL_ENV_PACKAGES",
    "RL_ZOO3_CHECKED_VERSION",
    "STORAGE_ATTEMPTS",
    "STORAGE_LOCK_TIMEOUT",
    "AtomicCheckpointCallback",
    "EvaluationACER",
    "acer_experiment_manager_class",
    "checkpoint_files",
    "convert_acer_params",
    "evaluation_buffer_size",
    "experiment_manager",
    "latest_checkpoint",
    "main",
    "prepare_study",
    "register_acer",
    "rl_zoo3_assumptions_broken",
    "sample_acer_params",
    "suggest_n_envs",
    "zoo_enjoy",
    "zoo_train",
]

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
and ``scripts/enjoy.py`` do the same.

Tuning (``-optimize``) samples ``n_envs`` too: rl-zoo3's sampler interface receives ``n_envs``
but cannot change it, so ``register_acer`` makes ``rl_zoo3.train`` use a subclass of its
``ExperimentManager`` (changed for ``--algo acer`` only) that draws ``n_envs`` for each trial
before the zoo creates the trial's envs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import threading
import types
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import optuna
    from rl_zoo3.exp_manager import ExperimentManager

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

#: Numbers of parallel envs drawn for a trial when tuning with ``register_acer(sample_n_envs=True)``
N_ENVS_CHOICES: tuple[int, ...] = (1, 2, 4, 8, 16)

#: Packages imported (when installed) if ``--env`` is not registered, as ``--gym-packages`` would
OPTIONAL_ENV_PACKAGES: tuple[str, ...] = ("gymnasium_robotics",)

#: The repository's hyperparameter file (present in a source checkout, e.g. an editable install)
DEFAULT_CONFIG_FILE = Path(__file__).resolve().parent.parent / "hyperparams" / f"{ALGO_NAME}.yml"

# Per-thread defaults of the trial being sampled (the zoo runs ``--n-jobs`` trials in threads)
_trial_context = threading.local()

_manager_class: type[ExperimentManager] | None = None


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
    activation, and (Box actions, ``n_actions > 0``) the initial log-std. ``n_envs`` is drawn by the
    experiment manager that ``register_acer`` installs (see :func:`suggest_n_envs`); here it is given.

    Sampled ``policy_kwargs`` are merged into the ``policy_kwargs`` of the YAML entry when the
    manager installed by ``register_acer`` runs the trial (so ``learn_std``,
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

    hyperparams = convert_acer_params(sampled)
    # Display the true values in the study
    for key in ("gamma", "average_decay"):
        trial.set_user_attr(key, hyperparams[key])

    base_policy_kwargs = getattr(_trial_context, "policy_kwargs", None)
    if isinstance(base_policy_kwargs, dict):
        hyperparams["policy_kwargs"] = {**base_policy_kwargs, **hyperparams["policy_kwargs"]}
    return hyperparams


def convert_acer_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Convert sampled values (``trial.params``) into ACER hyperparameters, as rl-zoo3's converters do.

    ``one_minus_gamma`` and ``one_minus_average_decay`` become ``gamma`` and ``average_decay``;
    ``net_arch`` (a name of :data:`NET_ARCHS`), ``activation_fn`` (a name of
    :data:`ACTIVATION_FNS`) and ``log_std_init`` go into ``policy_kwargs``; every other key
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
    if policy_kwargs:
        hyperparams["policy_kwargs"] = policy_kwargs
    return hyperparams


# ---------------------------------------------------------------------------------- registration


def _acer_experiment_manager() -> type[ExperimentManager]:
    """
    A subclass of rl-zoo3's ``ExperimentManager`` that also tunes ``n_envs`` (``--algo acer`` only).

    The zoo reads ``self.n_envs`` in its trial objective, after passing it to the sampler, to
    create the trial's envs and scale the evaluation frequency. Here ``n_envs`` is a property that
    returns the value drawn for the trial running in the current thread (``--n-jobs`` runs trials
    in threads), and the YAML value otherwise.

    :return: the class (created once, on first use)
    """
    global _manager_class
    if _manager_class is not None:
        return _manager_class

    from rl_zoo3.exp_manager import ExperimentManager

    class ACERExperimentManager(ExperimentManager):
        """rl-zoo3's ``ExperimentManager``; tuning ``--algo acer`` also draws ``n_envs``."""

        sample_n_envs: bool = True

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self._trial_state = threading.local()
            self._n_envs = 1
            super().__init__(*args, **kwargs)

        @property  # type: ignore[override]
        def n_envs(self) -> int:
            trial_n_envs = getattr(self._trial_state, "n_envs", None)
            return self._n_envs if trial_n_envs is None else trial_n_envs

        @n_envs.setter
        def n_envs(self, value: int) -> None:
            self._n_envs = value

        def objective(self, trial: optuna.Trial) -> float:
            if self.algo != ALGO_NAME:
                return super().objective(trial)
            if self.sample_n_envs:
                self._trial_state.n_envs = suggest_n_envs(trial)
            _trial_context.policy_kwargs = self._hyperparams.get("policy_kwargs")
            try:
                return super().objective(trial)
            finally:
                self._trial_state.n_envs = None
                _trial_context.policy_kwargs = None

    _manager_class = ACERExperimentManager
    return _manager_class


def register_acer(sample_n_envs: bool = True) -> None:
    """
    Make rl-zoo3 know ``--algo acer``; calling it again changes nothing.

    Adds ACER to ``rl_zoo3.utils.ALGOS`` (the dict that ``rl_zoo3.train``, ``enjoy``,
    ``exp_manager``, ``record_video``... import), :func:`sample_acer_params` to
    ``HYPERPARAMS_SAMPLER`` and :func:`convert_acer_params` to ``HYPERPARAMS_CONVERTER``, and makes
    ``rl_zoo3.train`` use an ``ExperimentManager`` that also tunes ``n_envs`` for ACER.

    :param sample_n_envs: Whether ``-optimize`` draws ``n_envs`` from :data:`N_ENVS_CHOICES` for
        each trial (False: the YAML's ``n_envs`` is kept)
    """
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt
    from rl_zoo3.utils import ALGOS

    from sb3_acer.acer import ACER

    ALGOS[ALGO_NAME] = ACER
    hyperparams_opt.HYPERPARAMS_SAMPLER[ALGO_NAME] = sample_acer_params
    # Present in rl-zoo3 2.9; its loader of a study's trial (--trial-id) needs it
    converters = getattr(hyperparams_opt, "HYPERPARAMS_CONVERTER", None)
    if converters is not None:
        converters[ALGO_NAME] = convert_acer_params
    manager = _acer_experiment_manager()
    manager.sample_n_envs = sample_n_envs  # type: ignore[attr-defined]
    rl_zoo3.train.ExperimentManager = manager  # type: ignore[attr-defined, misc]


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


def _ensure_load_from_hub() -> None:
    """
    Make ``rl_zoo3.enjoy`` importable where ``rl_zoo3.load_from_hub`` is not.

    rl-zoo3 2.9's ``load_from_hub`` imports ``requests``, which rl-zoo3 does not declare (recent
    ``huggingface_hub`` no longer needs it); ``enjoy`` imports it only to download agents from the
    hub. Where it cannot be imported, a stand-in whose ``download_from_hub`` raises that
    ``ImportError`` takes its place, so agents on disk can still be run.
    """
    try:
        importlib.import_module("rl_zoo3.load_from_hub")
    except ImportError as error:
        reason = error

        def download_from_hub(*args: Any, **kwargs: Any) -> None:
            raise ImportError(f"Downloading an agent from the Hugging Face hub needs rl_zoo3.load_from_hub: {reason}")

        stand_in = types.ModuleType("rl_zoo3.load_from_hub")
        stand_in.download_from_hub = download_from_hub  # type: ignore[attr-defined]
        sys.modules["rl_zoo3.load_from_hub"] = stand_in


def _run(entry: Any, prog: str, args: list[str]) -> None:
    saved_argv = sys.argv
    sys.argv = [prog, *args]
    try:
        entry()
    finally:
        sys.argv = saved_argv


def zoo_train(argv: Sequence[str] | None = None, conf_file: str | Path | None = None) -> None:
    """
    Register ACER and run ``rl_zoo3.train.train()`` on ``argv``: every zoo flag works.

    ``--algo`` defaults to ``acer``, and for ACER ``--conf-file conf_file`` is added unless
    ``--conf-file`` / ``-conf`` is given. Environment packages of :data:`OPTIONAL_ENV_PACKAGES`
    are imported when ``--env`` needs them (as ``--gym-packages`` would).

    :param argv: the zoo's command line without the program name (default: ``sys.argv[1:]``)
    :param conf_file: default hyperparameter file of ACER (None: :data:`DEFAULT_CONFIG_FILE` where it
        exists, else the zoo's own default, ``rl_zoo3/hyperparams/acer.yml``)
    """
    register_acer()
    if conf_file is None and DEFAULT_CONFIG_FILE.is_file():
        conf_file = DEFAULT_CONFIG_FILE
    args = _zoo_args(sys.argv[1:] if argv is None else argv, conf_file, True)
    _import_env_packages(_preparse(args).env)
    import rl_zoo3.train

    _run(rl_zoo3.train.train, sys.argv[0], args)


def zoo_enjoy(argv: Sequence[str] | None = None) -> None:
    """
    Register ACER and run ``rl_zoo3.enjoy.enjoy()`` on ``argv`` (``--algo`` defaults to ``acer``).

    The hyperparameters come from the trained agent's folder (``config.yml``), as in the zoo.

    :param argv: the zoo's command line without the program name (default: ``sys.argv[1:]``)
    """
    register_acer()
    args = _zoo_args(sys.argv[1:] if argv is None else argv, None, False)
    _import_env_packages(_preparse(args).env)
    _ensure_load_from_hub()
    import rl_zoo3.enjoy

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

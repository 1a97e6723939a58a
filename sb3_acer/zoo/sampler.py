"""
The Optuna sampler of ACER for rl-zoo3 (``HYPERPARAMS_SAMPLER["acer"]``) and its converter (``HYPERPARAMS_CONVERTER``).

:func:`sample_acer_params` draws the hyperparameters of a trial, :func:`convert_acer_params` turns sampled values
(``trial.params``) into ACER's constructor arguments, and :func:`suggest_n_envs` draws ``n_envs``, which the experiment
manager of :func:`sb3_acer.zoo.zoo_train` asks for (rl-zoo3's sampler interface receives ``n_envs`` but cannot change
it). Optuna is imported by the zoo, never by this module.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import optuna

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

# Per-thread defaults of the trial being sampled (the zoo runs ``--n-jobs`` trials in threads)
_trial_context = threading.local()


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
    average-network decay ``alpha``, entropy (not for an entry with a fixed std, ``learn_std=False``, whose entropy
    does not depend on the policy) and Q coefficients, discount, network size and
    activation, (Box actions, ``n_actions > 0``) the initial log-std, (Discrete actions)
    ``trust_region_space``, and, in the manager of :func:`zoo_train`, (LSTM policies) ``lstm_hidden_size`` and
    (``CnnPolicy``, ``CnnLstmPolicy``) ``random_shift``. ``n_envs`` is drawn by the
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
    base_policy_kwargs = getattr(_trial_context, "policy_kwargs", None)
    # A Gaussian with a fixed std (the entry's ``learn_std=False``) has an entropy that does not depend on the
    # policy's output: its ``ent_coef`` changes nothing, so it is not drawn (the entry's value is kept)
    fixed_std = n_actions > 0 and isinstance(base_policy_kwargs, dict) and base_policy_kwargs.get("learn_std") is False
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
        "q_coef": trial.suggest_float("q_coef", 0.1, 1.0),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-4, 0.1, log=True),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
        "activation_fn": trial.suggest_categorical("activation_fn", ["tanh", "relu"]),
    }
    if not fixed_std:
        sampled["ent_coef"] = trial.suggest_float("ent_coef", 1e-6, 0.1, log=True)
    if n_actions > 0:
        sampled["log_std_init"] = trial.suggest_float("log_std_init", -3.0, 0.5)
    else:  # Discrete: the trust region on the logits or on the probability vector (what delta means depends on it)
        sampled["trust_region_space"] = trial.suggest_categorical("trust_region_space", ["statistics", "probabilities"])
    if _is_recurrent(getattr(_trial_context, "policy", None)):
        sampled["lstm_hidden_size"] = trial.suggest_categorical("lstm_hidden_size", [16, 32, 64, 128, 256])
    if _is_cnn(getattr(_trial_context, "policy", None)):  # DrQ's augmentation of replayed images, in pixels
        sampled["random_shift"] = trial.suggest_categorical("random_shift", [0, 2, 4])

    hyperparams = convert_acer_params(sampled)
    # Display the true values in the study
    for key in ("gamma", "average_decay"):
        trial.set_user_attr(key, hyperparams[key])

    if isinstance(base_policy_kwargs, dict):
        hyperparams["policy_kwargs"] = {**base_policy_kwargs, **hyperparams["policy_kwargs"]}
    return hyperparams


def _policy_class(policy: Any) -> type | None:
    """A YAML entry's ``policy`` as a class: one of ``ACER.policy_aliases`` by name, or the class itself; else None."""
    if isinstance(policy, str):
        from sb3_acer import ACER

        policy = ACER.policy_aliases.get(policy)
    return policy if isinstance(policy, type) else None


def _is_recurrent(policy: Any) -> bool:
    """Whether a YAML entry's ``policy`` (a name or a class) is one of ACER's LSTM policies."""
    from sb3_acer.recurrent import ACERLstmPolicy

    policy_class = _policy_class(policy)
    return policy_class is not None and issubclass(policy_class, ACERLstmPolicy)


def _is_cnn(policy: Any) -> bool:
    """Whether a YAML entry's ``policy`` (a name or a class) is ``CnnPolicy`` or ``CnnLstmPolicy`` (image policies)."""
    from sb3_acer import CnnLstmPolicy, CnnPolicy

    policy_class = _policy_class(policy)
    return policy_class is not None and issubclass(policy_class, (CnnPolicy, CnnLstmPolicy))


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

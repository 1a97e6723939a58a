"""
The entry points of the zoo integration: :func:`zoo_train`, :func:`zoo_enjoy`, :func:`experiment_manager` and
:func:`main` (``python -m sb3_acer.zoo {train,enjoy}``; the repository's ``scripts/train.py`` and ``scripts/enjoy.py``).

Each registers ACER, completes the zoo command line (``--algo acer``, ``--conf-file`` :data:`DEFAULT_CONFIG_FILE`,
:data:`OPTIONAL_ENV_PACKAGES`) and runs rl-zoo3's own ``train()`` or ``enjoy()`` on it. rl-zoo3 is imported inside the
functions only.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_acer.zoo.evaluation import EvaluationACER
from sb3_acer.zoo.manager import (
    ALGO_NAME,
    _registered,
    _rl_zoo3_train_with_manager,
    acer_experiment_manager_class,
    register_acer,
)

if TYPE_CHECKING:  # pragma: no cover
    from rl_zoo3.exp_manager import ExperimentManager

#: Packages imported (when installed) if ``--env`` is not registered, as ``--gym-packages`` would
OPTIONAL_ENV_PACKAGES: tuple[str, ...] = ("gymnasium_robotics",)

#: The repository's hyperparameter file (present in a source checkout, e.g. an editable install)
DEFAULT_CONFIG_FILE = Path(__file__).resolve().parent.parent.parent / "hyperparams" / f"{ALGO_NAME}.yml"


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

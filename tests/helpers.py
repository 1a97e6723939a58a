"""Helpers shared by the test modules."""

import inspect
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm


def assert_same(a: Any, b: Any, path: str = "buffer") -> None:
    """Equal values of the same types, arrays with the same dtype and shape, recursively."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            assert_same(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


#: Constructor arguments that say where and how loudly a model runs, not what it learns
NOT_HYPERPARAMETERS = ("self", "policy", "env", "tensorboard_log", "verbose", "device", "_init_setup_model", "kwargs")


def hyperparameters(model: BaseAlgorithm) -> dict[str, Any]:
    """
    What a model learns with, comparable with ``==``: every constructor argument it keeps as an attribute, its class,
    policy class and ``n_envs``. Schedules (any callable that is not a class) become their values at progress 1, 0.5
    and 0; other objects without a value equality (action noise) their ``repr``.

    :param model: an SB3 model, built or loaded
    :return: argument name -> value
    """
    result: dict[str, Any] = {"class": type(model), "policy_class": model.policy_class, "n_envs": model.n_envs}
    result["lr_schedule"] = tuple(float(model.lr_schedule(progress)) for progress in (1.0, 0.5, 0.0))
    for name in inspect.signature(type(model).__init__).parameters:
        if name in NOT_HYPERPARAMETERS or not hasattr(model, name):
            continue
        value = getattr(model, name)
        if callable(value) and not isinstance(value, type):
            value = tuple(float(value(progress)) for progress in (1.0, 0.5, 0.0))
        elif not isinstance(value, (type(None), bool, int, float, str, tuple, list, dict, type)):
            value = repr(value)
        result[name] = value
    return result

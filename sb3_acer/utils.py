"""Helpers of ACER that are not ACER's maths: argument checks, gradient clipping, explained variance."""

import numpy as np
import torch as th
from stable_baselines3.common.noise import ActionNoise


def clip_grad_norm_(parameters: list[th.Tensor], max_norm: float) -> th.Tensor:
    """
    ``th.nn.utils.clip_grad_norm_`` (2-norm) for the parameters of one module, on one device: one kernel for
    the norms and one for the scaling (``clip_grad_norm_`` groups by device and dtype and copies each norm).

    :param parameters: parameters, their gradients are scaled in place
    :param max_norm: maximum 2-norm of all the gradients together
    :return: the 2-norm before clipping
    """
    grads = [param.grad for param in parameters if param.grad is not None]
    if not grads:
        return th.zeros((), device=parameters[0].device if parameters else None)
    with th.no_grad():
        total_norm = th.linalg.vector_norm(th.stack(th._foreach_norm(grads)))
        th._foreach_mul_(grads, th.clamp(max_norm / (total_norm + 1e-6), max=1.0))
    return total_norm


def explained_variance(prediction: th.Tensor, target: th.Tensor) -> th.Tensor:
    """``1 - Var[target - prediction] / Var[target]`` (NaN-free: 0 where the target is constant)."""
    target_var = target.var(unbiased=False)
    return th.where(target_var > 0, 1.0 - (target - prediction).var(unbiased=False) / target_var.clamp_min(1e-12), 0.0)


#: What the trust region (eq. 11-12) acts on: the distribution's statistics phi, or a Categorical's probability vector
TRUST_REGION_SPACES = ("statistics", "probabilities")


def check_arguments(
    n_steps: int,
    batch_size: int,
    replay_ratio: float,
    replay_start: int,
    truncation_clip: float,
    trust_region_delta: float,
    average_decay: float,
    n_sdn_samples: int,
    action_noise: ActionNoise | None,
    buffer_size: int,
    lstm_burn_in: int = 0,
    trust_region_space: str = "statistics",
    n_correction_samples: int = 1,
    random_shift: int = 0,
    target_kl: float | None = None,
) -> None:
    """Raise ``ValueError`` naming the first invalid ACER argument."""
    checks = [
        (isinstance(n_steps, (int, np.integer)) and n_steps >= 1, f"n_steps must be an integer >= 1, got {n_steps!r}"),
        (
            isinstance(batch_size, (int, np.integer)) and batch_size >= 1,
            f"batch_size must be an integer >= 1, got {batch_size!r}",
        ),
        (np.isfinite(replay_ratio) and replay_ratio >= 0, f"replay_ratio must be >= 0, got {replay_ratio!r}"),
        (replay_start >= 0, f"replay_start must be >= 0, got {replay_start!r}"),
        (
            isinstance(lstm_burn_in, (int, np.integer)) and lstm_burn_in >= 0,
            f"lstm_burn_in must be an integer >= 0, got {lstm_burn_in!r}",
        ),
        (
            isinstance(random_shift, (int, np.integer)) and random_shift >= 0,
            f"random_shift must be an integer >= 0 (pixels), got {random_shift!r}",
        ),
        (
            isinstance(buffer_size, (int, np.integer)) and buffer_size >= 1,
            f"buffer_size must be an integer >= 1, got {buffer_size!r}",
        ),
        (np.isfinite(truncation_clip) and truncation_clip >= 0, f"truncation_clip (c) must be >= 0, got {truncation_clip!r}"),
        (
            np.isfinite(trust_region_delta) and trust_region_delta > 0,
            f"trust_region_delta must be > 0, got {trust_region_delta!r}",
        ),
        (
            trust_region_space in TRUST_REGION_SPACES,
            f"trust_region_space must be one of {', '.join(map(repr, TRUST_REGION_SPACES))}, got {trust_region_space!r}",
        ),
        (0.0 <= average_decay <= 1.0, f"average_decay (alpha) must be in [0, 1], got {average_decay!r}"),
        (
            target_kl is None or (np.isfinite(target_kl) and target_kl > 0),
            f"target_kl must be None or > 0, got {target_kl!r}",
        ),
        (
            isinstance(n_sdn_samples, (int, np.integer)) and n_sdn_samples >= 1,
            f"n_sdn_samples must be an integer >= 1, got {n_sdn_samples!r}",
        ),
        (
            isinstance(n_correction_samples, (int, np.integer)) and n_correction_samples >= 1,
            f"n_correction_samples must be an integer >= 1, got {n_correction_samples!r}",
        ),
        (
            action_noise is None,
            f"ACER acts with its stochastic policy (the recorded mu): action_noise must be None, got {action_noise!r}",
        ),
    ]
    for ok, message in checks:
        if not ok:
            raise ValueError(message)

"""
Image augmentation of replayed observations: DrQ's random shift, as pure functions of tensors and spaces.

Kostrikov, Yarats and Fergus, 2020 (*Image Augmentation Is All You Need*, arXiv:2004.13649), and DrQ(epsilon) in
Agarwal et al., 2021 (arXiv:2108.13264), the Atari 100k agent: pad each image by ``pad`` pixels, repeating its
border pixels, and crop a window of the original size at a random offset. The same shift applies to every channel
(the frames of one stack move together); each observation gets its own shift.

Notation:

===================================  ===================  =========================================
DrQ                                  code                 here
===================================  ===================  =========================================
pad (4 on 84 x 84 Atari frames)      ``pad``              border width, in pixels
random shift (dy, dx) in [-pad, pad] ``shifts``           ``(N, 2)`` integers, row then column
aug(x): replicate-pad, then crop     ``shift_images``     pixel (i, j) of the output is pixel
                                                          (clip(i + dy), clip(j + dx)) of the input
===================================  ===================  =========================================
"""

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first

from sb3_acer.buffers import TensorObs, TrajectorySamples


def shift_images(images: th.Tensor, shifts: th.Tensor, channels_first: bool = True) -> th.Tensor:
    """
    Shift each image by its own offset, repeating the border pixels where the window leaves the image: the same as
    padding with the edge values and cropping at ``(pad + dy, pad + dx)``, without building the padded copy.

    :param images: ``(N, C, H, W)`` (or ``(N, H, W, C)`` when not ``channels_first``), any dtype
    :param shifts: ``(N, 2)`` integer offsets ``(dy, dx)``; output pixel ``(i, j)`` is input pixel ``(i + dy, j + dx)``,
        clipped to the image
    :param channels_first: whether the channel axis comes before the spatial axes
    :return: the shifted images, same shape and dtype
    """
    if images.ndim != 4:
        raise ValueError(f"shift_images needs a batch of images (N, C, H, W) or (N, H, W, C), got shape {tuple(images.shape)}")
    if shifts.shape != (images.shape[0], 2):
        raise ValueError(f"shifts must have shape (N, 2) = ({images.shape[0]}, 2), got {tuple(shifts.shape)}")
    if not channels_first:
        # (N, H, W, C) -> (N, C, H, W)
        return shift_images(images.permute(0, 3, 1, 2), shifts).permute(0, 2, 3, 1)
    n_images, n_channels, height, width = images.shape
    shifts = shifts.to(device=images.device, dtype=th.long)
    rows = (th.arange(height, device=images.device) + shifts[:, :1]).clamp(0, height - 1)  # (N, H)
    cols = (th.arange(width, device=images.device) + shifts[:, 1:]).clamp(0, width - 1)  # (N, W)
    # flat source pixel of each output pixel: (N, H, 1) * W + (N, 1, W) -> (N, H, W) -> (N, 1, H * W)
    source = (rows[:, :, None] * width + cols[:, None, :]).reshape(n_images, 1, height * width)
    # (N, C, H, W) -> (N, C, H * W), gathered along the pixels -> (N, C, H, W)
    flat = images.reshape(n_images, n_channels, height * width)
    return flat.gather(2, source.expand(n_images, n_channels, height * width)).reshape(images.shape)


def random_shifts(n_images: int, pad: int, device: th.device | str = "cpu") -> th.Tensor:
    """
    Offsets drawn uniformly from ``{-pad, ..., pad}`` for each axis, independently per image (torch's global
    generator, seeded by SB3's ``set_random_seed``).

    :param n_images: number of images ``N``
    :param pad: border width, in pixels (``>= 0``)
    :param device: where the offsets are made
    :return: ``(N, 2)`` integer offsets ``(dy, dx)``
    """
    if pad < 0:
        raise ValueError(f"pad must be >= 0, got {pad!r}")
    return th.randint(-pad, pad + 1, (n_images, 2), device=device)


def random_shift(images: th.Tensor, pad: int, channels_first: bool = True) -> th.Tensor:
    """
    DrQ's augmentation: each image shifted by a random offset in ``[-pad, pad]`` on each axis, borders repeated.

    :param images: ``(N, C, H, W)`` (or ``(N, H, W, C)`` when not ``channels_first``)
    :param pad: border width, in pixels; 0 returns ``images`` itself
    :param channels_first: whether the channel axis comes before the spatial axes
    :return: the shifted images, same shape and dtype
    """
    if pad == 0:
        return images
    return shift_images(images, random_shifts(images.shape[0], pad, images.device), channels_first)


def image_layout(observation_space: spaces.Space) -> dict[str | None, bool]:
    """
    The image observations of a space (SB3's ``is_image_space``: uint8, three axes, values 0-255) and their layout.

    :param observation_space: a ``Box`` or a ``Dict`` of spaces
    :return: for each image, its key (None for a ``Box`` space itself) and whether it is channel-first; empty if none
    """
    subspaces: dict[str | None, spaces.Space] = {None: observation_space}
    if isinstance(observation_space, spaces.Dict):
        subspaces = {key: space for key, space in observation_space.spaces.items()}
    return {
        key: is_image_space_channels_first(space)  # type: ignore[arg-type]
        for key, space in subspaces.items()
        if is_image_space(space, check_channels=False)
    }


def shift_observations(observations: TensorObs, layout: dict[str | None, bool], pad: int) -> TensorObs:
    """
    :func:`random_shift` applied to each image of a batch of observations, the other observations unchanged.

    :param observations: a tensor ``(N, ...)`` or a dict of them
    :param layout: :func:`image_layout` of their space
    :param pad: border width, in pixels
    :return: the observations, their images shifted (each row and each image its own offset)
    """
    if isinstance(observations, dict):
        return {key: random_shift(value, pad, layout[key]) if key in layout else value for key, value in observations.items()}
    return random_shift(observations, pad, layout[None]) if None in layout else observations


def shifted_images(observation_space: spaces.Space, pad: int) -> dict[str | None, bool]:
    """
    :func:`image_layout` of the space of ACER's ``random_shift=pad``, checked: a positive ``pad`` needs an image.

    :param observation_space: the observation space
    :param pad: ``random_shift``, in pixels
    :return: :func:`image_layout` of ``observation_space``
    """
    layout = image_layout(observation_space)
    if pad > 0 and not layout:
        raise ValueError(
            f"random_shift={pad} shifts image observations, but {observation_space} has none "
            "(uint8 images of shape (C, H, W) or (H, W, C)); use random_shift=0"
        )
    return layout


def shift_batch(batch: TrajectorySamples, layout: dict[str | None, bool], pad: int) -> TrajectorySamples:
    """
    A replayed batch with the images of its observations (segment, bootstrap, terminal and burn-in rows) shifted,
    each row by its own offset; actions, rewards and mu unchanged.

    :param batch: segments from the replay buffer
    :param layout: :func:`image_layout` of the observation space
    :param pad: border width, in pixels; 0 returns ``batch`` itself
    :return: the batch with shifted images
    """
    if pad == 0:
        return batch
    burn_in = batch.burn_in_observations
    return batch._replace(
        observations=shift_observations(batch.observations, layout, pad),
        burn_in_observations=None if burn_in is None else shift_observations(burn_in, layout, pad),
    )

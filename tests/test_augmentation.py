"""
DrQ's random shift (``random_shift``): the pure functions against a pad-and-crop reference, and what ``train()`` feeds
the networks with it: every replayed image a shifted copy of the sampled one, the on-policy segment as it was acted on.
"""

from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import counting_vec_env
from stable_baselines3.common.vec_env import VecFrameStack

from sb3_acer import ACER
from sb3_acer.augmentation import image_layout, random_shift, random_shifts, shift_images, shift_observations
from sb3_acer.buffers import TrajectorySamples

PAD = 3
CNN = dict(net_arch=[16], features_extractor_kwargs=dict(features_dim=16))


def pad_and_crop(image: np.ndarray, dy: int, dx: int, pad: int) -> np.ndarray:
    """The reference: one ``(C, H, W)`` image padded with its edge values, then cropped at ``(pad + dy, pad + dx)``."""
    _, height, width = image.shape
    padded = np.pad(image, ((0, 0), (pad, pad), (pad, pad)), mode="edge")
    return padded[:, pad + dy : pad + dy + height, pad + dx : pad + dx + width]


def matching_shifts(original: np.ndarray, shifted: np.ndarray, pad: int) -> list[tuple[int, int]]:
    """Every ``(dy, dx)`` in ``[-pad, pad]^2`` whose pad-and-crop of ``original`` is ``shifted`` (brute force)."""
    return [
        (dy, dx)
        for dy in range(-pad, pad + 1)
        for dx in range(-pad, pad + 1)
        if np.array_equal(pad_and_crop(original, dy, dx, pad), shifted)
    ]


@pytest.mark.parametrize("dtype", [th.uint8, th.float32])
def test_shift_images_is_pad_then_crop(dtype: th.dtype) -> None:
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, size=(40, 3, 11, 9))
    shifts = rng.integers(-4, 5, size=(40, 2))
    shifts[:3] = [[0, 0], [-4, 4], [4, -4]]  # no shift, and both extreme corners
    out = shift_images(th.as_tensor(images).to(dtype), th.as_tensor(shifts))
    assert out.dtype == dtype and out.shape == images.shape
    for image, (dy, dx), result in zip(images, shifts, out.numpy(), strict=True):
        np.testing.assert_array_equal(result, pad_and_crop(image, int(dy), int(dx), 4))
    np.testing.assert_array_equal(out[0].numpy(), images[0])


def test_shift_images_channels_last_moves_the_spatial_axes() -> None:
    rng = np.random.default_rng(1)
    images = rng.integers(0, 256, size=(6, 10, 12, 2)).astype(np.uint8)  # (N, H, W, C)
    shifts = rng.integers(-2, 3, size=(6, 2))
    out = shift_images(th.as_tensor(images), th.as_tensor(shifts), channels_first=False).numpy()
    for image, (dy, dx), result in zip(images, shifts, out, strict=True):
        expected = pad_and_crop(image.transpose(2, 0, 1), int(dy), int(dx), 2).transpose(1, 2, 0)
        np.testing.assert_array_equal(result, expected)


def test_random_shifts_cover_the_range_and_no_more() -> None:
    th.manual_seed(0)
    shifts = random_shifts(3000, 2)
    assert shifts.shape == (3000, 2)
    for axis in range(2):
        values, counts = th.unique(shifts[:, axis], return_counts=True)
        assert values.tolist() == [-2, -1, 0, 1, 2]
        assert counts.min() > 3000 / 5 * 0.8  # uniform: about 600 each
    assert random_shifts(5, 0).abs().max() == 0


def test_random_shift_zero_is_the_identity_and_bad_input_is_refused() -> None:
    images = th.arange(2 * 4 * 5, dtype=th.float32).reshape(2, 1, 4, 5)
    assert random_shift(images, 0) is images
    with pytest.raises(ValueError, match="pad must be >= 0, got -1"):
        random_shift(images, -1)
    with pytest.raises(ValueError, match=r"got shape \(4, 5\)"):
        shift_images(images[0, 0], th.zeros(4, 2))
    with pytest.raises(ValueError, match=r"shifts must have shape \(N, 2\) = \(2, 2\), got \(3, 2\)"):
        shift_images(images, th.zeros(3, 2))


def test_image_layout_and_shift_observations_of_a_dict() -> None:
    image = spaces.Box(0, 255, (1, 8, 8), np.uint8)
    last = spaces.Box(0, 255, (8, 8, 3), np.uint8)
    vector = spaces.Box(-1.0, 1.0, (3,), np.float32)
    assert image_layout(image) == {None: True}
    assert image_layout(last) == {None: False}
    assert image_layout(vector) == {}
    assert image_layout(spaces.Box(0.0, 1.0, (1, 8, 8), np.float32)) == {}  # not uint8: not an image for SB3
    layout = image_layout(spaces.Dict({"img": image, "vec": vector}))
    assert layout == {"img": True}
    th.manual_seed(0)
    observations = {"img": th.randint(0, 256, (64, 1, 8, 8), dtype=th.uint8), "vec": th.randn(64, 3)}
    shifted = shift_observations(observations, layout, 2)
    assert shifted["vec"] is observations["vec"]
    assert not th.equal(shifted["img"], observations["img"])
    assert shift_observations(observations["vec"], {}, 2) is observations["vec"]


def test_random_shift_needs_image_observations_and_an_integer() -> None:
    with pytest.raises(ValueError, match=r"random_shift=2 shifts image observations, but Box\(.*has none"):
        ACER("MlpPolicy", counting_vec_env(1), random_shift=2)
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match=rf"random_shift must be an integer >= 0 \(pixels\), got {bad!r}"):
            ACER("CnnPolicy", counting_vec_env(1, "frame"), random_shift=bad, policy_kwargs=CNN)


def spy_batches(model: ACER, monkeypatch: pytest.MonkeyPatch) -> tuple[list[Any], list[TrajectorySamples]]:
    """Record what ``train()`` takes from the buffer (``latest()`` and ``sample()``) and what reaches the networks."""
    taken: list[Any] = []
    seen: list[TrajectorySamples] = []
    buffer, policy = model.replay_buffer, model.policy
    latest, sample, forward = buffer.latest, buffer.sample, policy.batch_statistics_and_average

    def spy_latest(*args: Any, **kwargs: Any) -> TrajectorySamples:
        taken.append(("latest", latest(*args, **kwargs)))
        return taken[-1][1]

    def spy_sample(*args: Any, **kwargs: Any) -> TrajectorySamples:
        taken.append(("sample", sample(*args, **kwargs)))
        return taken[-1][1]

    def spy_forward(batch: TrajectorySamples) -> Any:
        seen.append(batch)
        return forward(batch)

    monkeypatch.setattr(buffer, "latest", spy_latest)
    monkeypatch.setattr(buffer, "sample", spy_sample)
    monkeypatch.setattr(policy, "batch_statistics_and_average", spy_forward)
    return taken, seen


def assert_rows_shifted(original: th.Tensor, augmented: th.Tensor, shifts: list[tuple[int, int]]) -> None:
    """Each row of ``augmented`` is ``original``'s pad-and-crop by one shift of ``[-PAD, PAD]^2`` on all channels."""
    assert augmented.shape == original.shape and augmented.dtype == original.dtype
    for row, (before, after) in enumerate(zip(original.cpu().numpy(), augmented.cpu().numpy(), strict=True)):
        found = matching_shifts(before, after, PAD)
        assert found, f"row {row} is no shift of the sampled observation within {PAD} pixels"
        shifts.append(found[0])


def check_train_batches(
    taken: list[Any], seen: list[TrajectorySamples], image_key: str | None = None
) -> dict[str, list[tuple[int, int]]]:
    """The on-policy batches reach the networks as taken, the replayed ones with every image row shifted."""
    assert len(taken) == len(seen) and sum(kind == "sample" for kind, _ in taken) >= 4
    shifts: dict[str, list[tuple[int, int]]] = {"segment": [], "burn-in": []}

    def image(observations: Any) -> th.Tensor:
        return observations if image_key is None else observations[image_key]

    for (kind, batch), fed in zip(taken, seen, strict=True):
        if kind == "latest":
            assert fed is batch
            continue
        assert_rows_shifted(image(batch.observations), image(fed.observations), shifts["segment"])
        if batch.burn_in_observations is not None:
            assert_rows_shifted(image(batch.burn_in_observations), image(fed.burn_in_observations), shifts["burn-in"])
        for name in ("actions", "rewards", "terminated", "truncated", "behaviour_stats", "truncated_index"):
            assert getattr(fed, name) is getattr(batch, name), name
        if image_key is not None:
            for key in batch.observations:
                if key != image_key:
                    assert fed.observations[key] is batch.observations[key], key
    # the offsets are random: both signs on both axes (the zero shift is not everywhere), in each kind of row
    for kind, found in shifts.items():
        if found:
            dys, dxs = zip(*found, strict=True)
            assert min(dys) < 0 < max(dys) and min(dxs) < 0 < max(dxs), f"{kind} rows unshifted"
    return shifts


def test_train_shifts_replayed_frame_stacks_and_not_the_on_policy_segment(monkeypatch: pytest.MonkeyPatch) -> None:
    env = VecFrameStack(counting_vec_env(2, "frame", lengths=[(7,), (5,)]), n_stack=2)
    model = ACER(
        "CnnPolicy", env, n_steps=4, batch_size=4, replay_ratio=2.0, replay_start=0, buffer_size=400, random_shift=PAD,
        policy_kwargs=CNN, seed=0,
    )  # fmt: skip
    taken, seen = spy_batches(model, monkeypatch)
    model.learn(64)
    assert type(model.replay_buffer).__name__ == "FrameStackTrajectoryReplayBuffer"
    check_train_batches(taken, seen)


def test_train_shifts_only_the_images_of_dict_observations(monkeypatch: pytest.MonkeyPatch) -> None:
    model = ACER(
        "MultiInputPolicy", counting_vec_env(2, "dict", lengths=[(6,), (4,)]), n_steps=4, batch_size=4,
        replay_ratio=2.0, replay_start=0, buffer_size=400, random_shift=PAD,
        policy_kwargs=dict(net_arch=[16], features_extractor_kwargs=dict(cnn_output_dim=8)), seed=0,
    )  # fmt: skip
    taken, seen = spy_batches(model, monkeypatch)
    model.learn(64)
    check_train_batches(taken, seen, image_key="img")


def test_train_shifts_the_burn_in_of_recurrent_policies(monkeypatch: pytest.MonkeyPatch) -> None:
    model = ACER(
        "CnnLstmPolicy", counting_vec_env(2, "frame", lengths=[(9,), (6,)]), n_steps=4, batch_size=4,
        replay_ratio=2.0, replay_start=0, buffer_size=400, lstm_burn_in=2, random_shift=PAD,
        policy_kwargs=dict(CNN, lstm_hidden_size=8), seed=0,
    )  # fmt: skip
    taken, seen = spy_batches(model, monkeypatch)
    model.learn(64)
    assert len(check_train_batches(taken, seen)["burn-in"]) >= 16


def test_without_random_shift_train_feeds_the_replay_as_sampled(monkeypatch: pytest.MonkeyPatch) -> None:
    model = ACER(
        "CnnPolicy", counting_vec_env(2, "frame"), n_steps=4, batch_size=4, replay_ratio=2.0, replay_start=0,
        buffer_size=400, policy_kwargs=CNN, seed=0,
    )  # fmt: skip
    taken, seen = spy_batches(model, monkeypatch)
    model.learn(64)
    assert any(kind == "sample" for kind, _ in taken)
    assert all(fed is batch for (_, batch), fed in zip(taken, seen, strict=True))


def test_random_shift_survives_save_and_load(tmp_path: Any) -> None:
    model = ACER("CnnPolicy", counting_vec_env(1, "frame"), n_steps=4, random_shift=PAD, policy_kwargs=CNN)
    model.save(tmp_path / "model.zip")
    loaded = ACER.load(tmp_path / "model.zip", env=counting_vec_env(1, "frame"))
    assert loaded.random_shift == PAD and loaded._image_layout == {None: True}
    with pytest.raises(ValueError, match="random_shift must be an integer >= 0"):  # a load-time override is checked
        ACER.load(tmp_path / "model.zip", env=counting_vec_env(1, "frame"), random_shift=-2)

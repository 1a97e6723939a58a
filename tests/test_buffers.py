"""
Invariants of the trajectory replay buffer, used directly and through ACER, through its public methods.

Most environments here are ``helpers.CountingEnv`` with vector observations ``[count, episode_step, env_id]``, where
``count`` is the number of steps this env instance ever took (it is *not* reset by ``reset()``), and the
reward of a step is the ``count`` of the observation it was taken in. So the time order of stored steps
is readable from the data itself: consecutive steps of one env have consecutive counts, the observation
that follows a step ``[c, s, i]`` is ``[c + 1, s + 1, i]`` (also the terminal observation of an episode
cut after it), while the reset observation is ``[c + 1, 0, i]``.
"""

from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import as_numpy, assert_replay_buffer_round_trip, counting_vec_env
from stable_baselines3.common.callbacks import BaseCallback

from sb3_acer import ACER
from sb3_acer.buffers import DictTrajectoryReplayBuffer, TrajectoryReplayBuffer, TrajectorySamples
from sb3_acer.terms import next_state_values

TINY = dict(net_arch=[16])


def fill_direct(buffer: TrajectoryReplayBuffer, n_steps: int, truncate_every: int | None = None, start: int = 0) -> None:
    """Add ``n_steps`` steps of counter observations ``[t, t % 7, env]`` (or the dict version) with reward ``t``."""
    n_envs = buffer.n_envs
    for t in range(start, start + n_steps):

        def obs_at(step: int) -> Any:
            vec = np.array([[step, step % 7, env] for env in range(n_envs)], dtype=np.float32)
            if isinstance(buffer.observation_space, spaces.Dict):
                img = np.zeros((n_envs, *buffer.observation_space["img"].shape), dtype=np.uint8)
                img[..., 0, 0, 0] = step % 256
                return {"vec": vec, "img": img}
            return vec

        done = np.zeros(n_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(n_envs)]
        if truncate_every is not None and (t + 1) % truncate_every == 0:
            done[:] = True
            infos = [{"TimeLimit.truncated": True} for _ in range(n_envs)]
        buffer.add(
            obs_at(t),
            obs_at(t + 1),
            np.zeros(n_envs, dtype=np.int64),
            np.full(n_envs, t, dtype=np.float32),
            done,
            infos,
            behaviour_stats=np.full((n_envs, buffer.behaviour_dim), -np.log(2.0), dtype=np.float32),
        )


def spy_batches(buffer: TrajectoryReplayBuffer) -> list[TrajectorySamples]:
    """Keep every batch the buffer's ``sample`` and ``latest`` return (ACER trains on nothing else)."""
    batches: list[TrajectorySamples] = []

    def spy(method: Any) -> Any:
        def recording(*args: Any, **kwargs: Any) -> TrajectorySamples:
            batch = method(*args, **kwargs)
            batches.append(batch)
            return batch

        return recording

    buffer.sample, buffer.latest = spy(buffer.sample), spy(buffer.latest)  # type: ignore[method-assign]
    return batches


def flat_obs(batch: TrajectorySamples) -> np.ndarray:
    obs = batch.observations["vec"] if isinstance(batch.observations, dict) else batch.observations
    return obs.cpu().numpy()


def check_segments_consecutive(batch: TrajectorySamples, env_indices: np.ndarray | None = None) -> np.ndarray:
    """Every segment is ``n_steps`` consecutive steps of one env, and its bootstrap row follows it; returns the starts."""
    n_steps, n_seg = batch.rewards.shape
    obs = flat_obs(batch)
    steps = obs[: n_steps * n_seg].reshape(n_steps, n_seg, -1)
    counts = steps[..., 0]
    np.testing.assert_array_equal(counts[1:] - counts[:-1], 1.0)  # time order, never across the write pointer
    np.testing.assert_array_equal(batch.rewards.cpu().numpy(), counts)  # rewards belong to the same rows
    assert (steps[..., 2] == steps[:1, :, 2]).all()  # one env per segment
    if env_indices is not None:
        np.testing.assert_array_equal(steps[0, :, 2], env_indices)
    bootstrap = obs[n_steps * n_seg : n_steps * n_seg + n_seg]
    np.testing.assert_array_equal(bootstrap[:, 0], counts[-1] + 1)
    np.testing.assert_array_equal(bootstrap[:, 2], steps[-1, :, 2])
    return counts[0]


# ---------------------------------------------------------------------------------------------- write pointer


@pytest.mark.parametrize("n_added", [7, 27])
def test_direct_segments_never_cross_write_pointer(n_added: int) -> None:
    space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    buffer = TrajectoryReplayBuffer(20, space, spaces.Discrete(2), device="cpu", n_envs=2)  # 10 steps per env
    fill_direct(buffer, n_added)
    assert buffer.full == (n_added >= 10)
    oldest = max(0, n_added - 10)
    np.random.seed(0)
    starts, envs = set(), set()
    for _ in range(50):
        batch = buffer.sample(8, n_steps=4)
        assert batch.rewards.shape == (4, 8)
        first = check_segments_consecutive(batch)
        assert (first >= oldest).all() and (first + 3 <= n_added - 1).all()
        starts.update(first.tolist())
        envs.update(flat_obs(batch)[:8, 2].tolist())
    # uniform over every valid segment: all of them are drawn, including the one ending at the newest step
    assert starts == set(range(oldest, n_added - 3))
    assert envs == {0.0, 1.0}
    latest = buffer.latest(4)
    np.testing.assert_array_equal(check_segments_consecutive(latest, np.arange(2)), [n_added - 4] * 2)
    # the bootstrap of the newest segment is the observation after the newest step
    np.testing.assert_array_equal(flat_obs(latest)[8:10, 0], [n_added, n_added])


def test_acer_segments_never_cross_write_pointer() -> None:
    """Every batch ACER trains on (on-policy and replayed) is consecutive in time, while the buffer wraps."""
    model = ACER(
        "MlpPolicy",
        counting_vec_env(2, time_limits=5),
        n_steps=4,
        buffer_size=2 * 11,  # 11 steps per env: not a multiple of n_steps, so the pointer is anywhere
        batch_size=6,
        replay_ratio=2.0,
        replay_start=0,
        policy_kwargs=TINY,
        seed=1,
    )
    batches = spy_batches(model.replay_buffer)
    model.learn(200)
    buffer = model.replay_buffer
    assert buffer.full
    assert len(batches) == model._n_updates
    replayed = [batch for batch in batches if batch.rewards.shape[1] == 6]
    assert len(replayed) > 10
    for batch in batches:
        check_segments_consecutive(batch)
    # batches contain episode ends (time limit 5 < segment windows) and the data is the newest 11 steps per env
    assert any(batch.truncated.sum() > 0 for batch in replayed)
    counts = buffer.observations[..., 0]
    np.testing.assert_array_equal(np.sort(counts, axis=0), np.arange(100 - 11, 100)[:, None].repeat(2, 1))


# ---------------------------------------------------------------------------------------------- learn() seams


def test_learn_seam_closed_with_reset() -> None:
    model = ACER("MlpPolicy", counting_vec_env(2), n_steps=4, buffer_size=400, replay_start=0, policy_kwargs=TINY, seed=0)
    model.learn(16)
    buffer = model.replay_buffer
    row = buffer.newest
    after = buffer.next_observation.copy()
    np.testing.assert_array_equal(after, model._last_obs)  # the observation that followed the newest step
    np.testing.assert_array_equal(after[:, :2], [[8, 8], [8, 8]])
    assert buffer.truncated.sum() == 0 and buffer.terminated.sum() == 0
    model.learn(16, reset_num_timesteps=True)
    assert buffer is model.replay_buffer
    np.testing.assert_array_equal(buffer.truncated[row], [1.0, 1.0])
    np.testing.assert_array_equal(buffer.terminated[row], [0.0, 0.0])
    for env_idx in range(2):
        np.testing.assert_array_equal(buffer.terminal_observations[(row, env_idx)], after[env_idx])
    # nothing else was cut, and the step after the seam starts a new episode (the env was reset)
    assert buffer.truncated.sum() == 2
    np.testing.assert_array_equal(buffer.observations[row + 1, :, 1], [0, 0])
    # a segment across the seam bootstraps its last step before the seam from the observation after it
    np.random.seed(0)
    batch = buffer.sample(32, n_steps=4)
    assert batch.truncated[:-1].sum() > 0  # segments with the seam inside them
    check_next_values(model, batch)


def test_learn_seam_absent_without_reset() -> None:
    model = ACER("MlpPolicy", counting_vec_env(2), n_steps=4, buffer_size=400, replay_start=0, policy_kwargs=TINY, seed=0)
    model.learn(16)
    buffer = model.replay_buffer
    row = buffer.newest
    after = buffer.next_observation.copy()
    model.learn(16, reset_num_timesteps=False)
    assert buffer.truncated.sum() == 0
    assert buffer.terminal_observations == {}
    # the episode goes on: the next stored observation is the one that followed the newest step
    np.testing.assert_array_equal(buffer.observations[row + 1], after)
    np.testing.assert_array_equal(buffer.observations[: buffer.pos, 0, 1], np.arange(buffer.pos))


# ---------------------------------------------------------------------------------------------- truncation vs termination


def _values(model: ACER, obs: np.ndarray | th.Tensor) -> th.Tensor:
    obs_tensor = th.as_tensor(np.asarray(obs, dtype=np.float32))
    with th.no_grad():
        stats, latent = model.policy.statistics(obs_tensor)
        return model.policy.critic.values(stats, latent)


def check_next_values(model: ACER, batch: TrajectorySamples) -> th.Tensor:
    """ACER's bootstrap values equal V of the observation that really followed each step, 0 where terminated."""
    n_steps, n_seg = batch.rewards.shape
    n_rows = n_steps * n_seg
    with th.no_grad():
        stats_all, latent_all = model.policy.statistics(batch.observations)
        values_all = model.policy.critic.values(stats_all, latent_all)
        next_values = next_state_values(values_all, batch)
    steps = batch.observations[:n_rows].cpu().numpy()
    following = steps + np.array([1, 1, 0], dtype=np.float32)  # [c, s, i] -> [c + 1, s + 1, i]
    expected = _values(model, following).view(n_steps, n_seg) * (1.0 - batch.terminated)
    th.testing.assert_close(next_values, expected, rtol=1e-5, atol=1e-5)
    return next_values


@pytest.mark.parametrize("action_space", [spaces.Discrete(2), spaces.Box(-1.0, 1.0, (2,), np.float32)])
def test_truncation_vs_termination(action_space: spaces.Space) -> None:
    # env 0: episodes cut by a TimeLimit after 3 steps; env 1: episodes terminate after 3 steps
    env = counting_vec_env(2, lengths=[None, (3,)], time_limits=[3, None], action_space=action_space)
    model = ACER("MlpPolicy", env, n_steps=4, buffer_size=200, replay_start=0, policy_kwargs=TINY, seed=0)
    model.learn(40)
    buffer = model.replay_buffer
    n = buffer.pos
    third = buffer.observations[:n, :, 1] == 2  # the third step of every episode ends it
    assert third.sum() >= 10
    np.testing.assert_array_equal(buffer.truncated[:n, 0], third[:, 0])
    np.testing.assert_array_equal(buffer.terminated[:n, 0], 0.0)
    np.testing.assert_array_equal(buffer.terminated[:n, 1], third[:, 1])
    np.testing.assert_array_equal(buffer.truncated[:n, 1], 0.0)
    # terminal observations are kept for the truncated steps only, and are the real last observations
    assert set(buffer.terminal_observations) == {(int(r), 0) for r in np.nonzero(third[:, 0])[0]}
    for (row, env_idx), terminal in buffer.terminal_observations.items():
        np.testing.assert_array_equal(terminal, buffer.observations[row, env_idx] + [1, 1, 0])
        np.testing.assert_array_equal(terminal[1], 3)  # not the reset observation [c + 1, 0, i]

    np.random.seed(0)
    batch = buffer.sample(16, n_steps=4)
    assert batch.truncated.sum() > 0 and batch.terminated.sum() > 0
    assert (batch.truncated * batch.terminated).sum() == 0
    next_values = check_next_values(model, batch)
    truncated = batch.truncated.bool()
    assert (next_values[batch.terminated.bool()] == 0).all()
    assert (next_values[truncated] != 0).all()
    # the test can tell the terminal observation from the reset one
    steps = batch.observations[: 4 * 16].view(4, 16, 3)[truncated]
    terminal_values = _values(model, steps + th.tensor([1.0, 1.0, 0.0]))
    reset_values = _values(model, steps * th.tensor([1.0, 0.0, 1.0]) + th.tensor([1.0, 0.0, 0.0]))
    th.testing.assert_close(next_values[truncated], terminal_values, rtol=1e-5, atol=1e-5)
    assert not th.allclose(terminal_values, reset_values, atol=1e-4)


# ---------------------------------------------------------------------------------------------- mu is the acting policy


class BehaviourCheck(BaseCallback):
    """At the end of every rollout (acting parameters still in place), recompute mu on the stored observations."""

    def __init__(self, n_steps: int) -> None:
        super().__init__()
        self.n_steps = n_steps
        self.checked = 0
        self.param_snapshots: list[th.Tensor] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        model: ACER = self.model  # type: ignore[assignment]
        buffer = model.replay_buffer
        rows = np.arange(buffer.pos - self.n_steps, buffer.pos)
        obs = th.as_tensor(buffer.observations[rows].reshape(-1, 3))
        with th.no_grad():
            stats, _ = model.policy.statistics(obs)
            expected = model.policy.distribution.behaviour_statistics(stats).cpu().numpy()
        np.testing.assert_allclose(buffer.behaviour_stats[rows].reshape(expected.shape), expected, rtol=1e-5, atol=1e-6)
        self.param_snapshots.append(th.nn.utils.parameters_to_vector(model.policy.action_net.parameters()).clone())
        self.checked += 1


@pytest.mark.parametrize("discrete", [True, False])
def test_stored_mu_is_acting_distribution(discrete: bool) -> None:
    low, high = np.array([0.0, -2.0], np.float32), np.array([1.0, 6.0], np.float32)
    action_space = spaces.Discrete(3) if discrete else spaces.Box(low, high, dtype=np.float32)
    env = counting_vec_env(2, time_limits=7, action_space=action_space)
    policy_kwargs = dict(TINY) if discrete else dict(TINY, log_std_init=0.5)
    model = ACER(
        "MlpPolicy", env, n_steps=8, buffer_size=400, replay_start=0, learning_rate=1e-2, policy_kwargs=policy_kwargs, seed=0
    )
    callback = BehaviourCheck(8)
    model.learn(96, callback=callback)
    assert callback.checked == 6
    # the policy changed between rollouts, so the check really used the parameters of acting time
    assert not th.allclose(callback.param_snapshots[0], callback.param_snapshots[-1])
    buffer = model.replay_buffer
    stored = buffer.actions[: buffer.pos]
    for env_idx, inner in enumerate(env.envs):
        received = np.array(inner.unwrapped.received_actions)  # type: ignore[attr-defined]
        assert len(received) == buffer.pos
        if discrete:
            np.testing.assert_array_equal(received, stored[:, env_idx])
            log_probs = buffer.behaviour_stats[: buffer.pos, env_idx]
            np.testing.assert_allclose(np.exp(log_probs).sum(-1), 1.0, rtol=1e-5)
        else:
            raw = stored[:, env_idx]
            # the env got the clipped sample rescaled to the bounds; the buffer keeps the raw sample
            np.testing.assert_allclose(received, low + 0.5 * (np.clip(raw, -1, 1) + 1.0) * (high - low), rtol=1e-5, atol=1e-5)
            assert (np.abs(raw) > 1.0).mean() > 0.2
            assert ((received >= low) & (received <= high)).all()
    if not discrete:
        # the stored actions are distributed as the stored mu: standardised, they are N(0, 1)
        stats = buffer.behaviour_stats[: buffer.pos]
        mean, log_std = stats[..., :2], stats[..., 2:]
        z = (stored - mean) / np.exp(log_std)
        assert abs(z.mean()) < 0.25 and abs(z.std() - 1.0) < 0.15


# ---------------------------------------------------------------------------------------------- sample contents


def test_sample_rows_and_terminal_observations() -> None:
    space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    buffer = TrajectoryReplayBuffer(2 * 30, space, spaces.Discrete(2), device="cpu", n_envs=2)
    fill_direct(buffer, 45, truncate_every=4)
    np.random.seed(3)
    batch = buffer.sample(5, n_steps=6)
    n_trunc = int(batch.truncated.sum())
    assert n_trunc > 0
    assert batch.observations.shape == (6 * 5 + 5 + n_trunc, 3)
    assert batch.actions.shape == (6, 5) and batch.behaviour_stats.shape == (6, 5, 2)
    assert batch.truncated_index.shape == (n_trunc,)
    obs = batch.observations.numpy()
    flat_truncated = batch.truncated.flatten().numpy()
    np.testing.assert_array_equal(np.nonzero(flat_truncated)[0], np.sort(batch.truncated_index.numpy()))
    for k, index in enumerate(batch.truncated_index.numpy()):
        step = obs[index]
        assert (step[0] + 1) % 4 == 0
        np.testing.assert_array_equal(obs[6 * 5 + 5 + k], [step[0] + 1, (step[0] + 1) % 7, step[2]])


@pytest.mark.parametrize("dict_obs", [False, True])
def test_sample_dtypes_images_and_dict(dict_obs: bool) -> None:
    img_space = spaces.Box(0, 255, (8, 8, 1), np.uint8)
    vec_space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    if dict_obs:
        space: spaces.Space = spaces.Dict({"vec": vec_space, "img": img_space})
        buffer: TrajectoryReplayBuffer = DictTrajectoryReplayBuffer(2 * 20, space, spaces.Discrete(2), device="cpu", n_envs=2)
        assert buffer.observations["img"].dtype == np.uint8
        assert buffer.observations["vec"].shape == (20, 2, 3)
        fill_direct(buffer, 25, truncate_every=5)
    else:
        buffer = TrajectoryReplayBuffer(2 * 20, img_space, spaces.Discrete(2), device="cpu", n_envs=2)
        assert buffer.observations.dtype == np.uint8
        for t in range(25):
            obs = np.full((2, 8, 8, 1), t, np.uint8)
            done = np.array([(t + 1) % 5 == 0] * 2)
            infos = [{"TimeLimit.truncated": bool(d)} for d in done]
            buffer.add(obs, obs + 1, np.zeros(2), np.full(2, t), done, infos, behaviour_stats=np.zeros((2, 2)))
    np.random.seed(0)
    batch = buffer.sample(4, n_steps=3)
    n_rows = 3 * 4 + 4 + int(batch.truncated.sum())
    if dict_obs:
        assert set(batch.observations) == {"vec", "img"}
        assert batch.observations["img"].dtype == th.uint8 and batch.observations["img"].shape == (n_rows, 8, 8, 1)
        assert batch.observations["vec"].dtype == th.float32 and batch.observations["vec"].shape == (n_rows, 3)
        # the keys are sampled together: row by row they describe the same step
        np.testing.assert_array_equal(batch.observations["img"][:, 0, 0, 0].numpy(), batch.observations["vec"][:, 0].numpy())
        check_segments_consecutive(batch)
    else:
        assert batch.observations.dtype == th.uint8 and batch.observations.shape == (n_rows, 8, 8, 1)
        counts = batch.observations[: 3 * 4, 0, 0, 0].view(3, 4).numpy().astype(int)
        np.testing.assert_array_equal(counts[1:] - counts[:-1], 1)
        np.testing.assert_array_equal(batch.rewards.numpy(), counts)


def test_acer_bootstrap_of_newest_segment_is_current_obs() -> None:
    model = ACER("MlpPolicy", counting_vec_env(3, time_limits=6), n_steps=5, buffer_size=300, policy_kwargs=TINY, seed=0)
    model.learn(45)
    latest = model.replay_buffer.latest(5)
    check_segments_consecutive(latest, np.arange(3))
    np.testing.assert_array_equal(latest.observations[15:18].numpy(), model._last_obs)


def test_acer_dict_and_image_observations_stored_per_key() -> None:
    from stable_baselines3.common.envs import SimpleMultiObsEnv

    model = ACER(
        "MultiInputPolicy",
        SimpleMultiObsEnv(random_start=False),
        n_steps=4,
        buffer_size=100,
        replay_start=0,
        policy_kwargs=dict(TINY, features_extractor_kwargs=dict(cnn_output_dim=8)),
        seed=0,
    )
    model.learn(24)
    buffer = model.replay_buffer
    assert isinstance(buffer, DictTrajectoryReplayBuffer)
    assert buffer.observations["img"].dtype == np.uint8 and buffer.observations["img"].shape == (100, 1, 1, 64, 64)
    assert buffer.observations["vec"].dtype == np.float64 and buffer.observations["vec"].shape == (100, 1, 5)
    batch = buffer.sample(3, n_steps=4)
    assert batch.observations["img"].dtype == th.uint8
    assert batch.observations["img"].shape[0] == batch.observations["vec"].shape[0] == 12 + 3 + int(batch.truncated.sum())


# ---------------------------------------------------------------------------------------------- persistence


@pytest.mark.parametrize("dict_obs", [False, True])
def test_save_load_replay_buffer_round_trip(tmp_path: Any, dict_obs: bool) -> None:
    env = counting_vec_env(2, "dict" if dict_obs else "vector", time_limits=5)
    if dict_obs:
        kwargs: dict[str, Any] = dict(
            policy="MultiInputPolicy", policy_kwargs=dict(TINY, features_extractor_kwargs=dict(cnn_output_dim=8))
        )
    else:
        kwargs = dict(policy="MlpPolicy", policy_kwargs=TINY)
    model = ACER(env=env, n_steps=4, buffer_size=2 * 13, replay_start=0, seed=0, **kwargs)
    model.learn(40)
    buffer = model.replay_buffer
    assert buffer.full and len(buffer.terminal_observations) > 0
    other = ACER(env=env, n_steps=4, buffer_size=2 * 13, seed=1, **kwargs)
    loaded = assert_replay_buffer_round_trip(model, other, tmp_path / "buffer.pkl", truncate_last_traj=False)  # as saved
    other.learn(8, reset_num_timesteps=False)  # and goes on being filled
    assert loaded is other.replay_buffer and loaded.pos != buffer.pos


def test_buffer_survives_learn_calls() -> None:
    model = ACER("MlpPolicy", counting_vec_env(2, time_limits=6), n_steps=4, buffer_size=400, policy_kwargs=TINY, seed=0)
    buffer = model.replay_buffer
    model.learn(24)
    assert model.replay_buffer is buffer and buffer.size() == 12
    first = buffer.observations[:12].copy()
    model.learn(24)  # reset_num_timesteps=True
    assert model.replay_buffer is buffer and buffer.size() == 24
    model.learn(16, reset_num_timesteps=False)
    assert model.replay_buffer is buffer and buffer.size() == 32
    np.testing.assert_array_equal(buffer.observations[:12], first)


# ---------------------------------------------------------------------------------------------- seeding


def test_sampling_is_seeded() -> None:
    model = ACER("MlpPolicy", counting_vec_env(2, time_limits=4), n_steps=4, buffer_size=200, policy_kwargs=TINY, seed=0)
    model.learn(80)

    def draw(seed: int) -> list[np.ndarray]:
        model.set_random_seed(seed)
        return [as_numpy(x) for x in model.replay_buffer.sample(6, n_steps=4)]

    first, again, other = draw(7), draw(7), draw(8)
    for x, y in zip(first, again):
        np.testing.assert_array_equal(x, y)
    assert not all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(first, other))


def test_discrete_observations_with_truncation() -> None:
    """A Discrete observation comes from the env as a scalar per env: its terminal observation is stored like a row."""
    from stable_baselines3.common.envs import IdentityEnv

    model = ACER("MlpPolicy", IdentityEnv(3, ep_length=4), n_steps=3, buffer_size=50, replay_start=0, policy_kwargs=TINY)
    model.learn(30)
    buffer = model.replay_buffer
    assert buffer.truncated[:30].sum() == 7  # time limits at steps 4, 8, ..., 28
    for terminal in buffer.terminal_observations.values():
        assert terminal.shape == buffer.observations.shape[2:] == (1,)
        assert 0 <= terminal[0] < 3
    batch = buffer.sample(8, n_steps=3)
    assert batch.observations.shape == (3 * 8 + 8 + int(batch.truncated.sum()), 1)

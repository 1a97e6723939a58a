"""
Mutation check of ACER's update wiring: plant single-line breakages, one at a time, and run the fast suite on each.

Every mutant below is a change an adversary would make to the update (a swapped argument, a dropped term, a wrong
detach, sign or index, an off-by-one in a segment). Each is applied to a copy of the package in a temporary folder,
then the wiring tests (``tests/test_wiring.py``, ``tests/test_recurrent.py``, ``tests/test_augmentation.py``,
``tests/test_target_kl.py``) run on it and, if they pass, the whole fast suite: a mutant is *caught* when some test
fails. The check fails (exit code 1) if any mutant survives, and stops if the fast suite does not pass unmutated.

    python scripts/mutation_check.py                 # every mutant, report in docs/mutation_report.md
    python scripts/mutation_check.py --only M03 M07  # some of them
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the tests of what train() feeds each piece, run first on every mutant (then the whole fast suite if they pass)
FIRST_STAGE = [
    "tests/test_wiring.py",
    "tests/test_recurrent.py",
    "tests/test_augmentation.py",
    "tests/test_target_kl.py",
]


@dataclass(frozen=True)
class Mutant:
    """One planted breakage: ``original`` (found exactly once in ``path``) replaced by ``mutated``."""

    name: str
    path: str
    original: str
    mutated: str
    description: str


MUTANTS = [
    # ---------------------------------------------------------------- acer.py: what train() feeds the pieces
    Mutant(
        "M01",
        "sb3_acer/terms.py",
        "        q_opc,\n",
        "        q_ret,\n",
        "eq. 16: Q^ret instead of Q_opc in the continuous policy gradient",
    ),
    Mutant(
        "M02",
        "sb3_acer/terms.py",
        "value_target = (th.clamp(ratio, max=1.0) * (q_ret - q_taken) + values).detach()",
        "value_target = ((q_ret - q_taken) + values).detach()",
        "eq. 14: the min(1, rho) weight of the value target dropped",
    ),
    Mutant(
        "M03",
        "sb3_acer/terms.py",
        "traces = retrace_traces(log_ratio, distribution.action_dim).view(n_steps, n_seg)",
        "traces = retrace_traces(log_ratio).view(n_steps, n_seg)",
        "continuous traces without the 1/d root",
    ),
    Mutant(
        "M04",
        "sb3_acer/terms.py",
        "retrace_traces(log_ratio).view(n_steps, n_seg),  # min(1, rho)",
        "th.clamp(ratio, max=truncation_clip).view(n_steps, n_seg),  # min(1, rho)",
        "discrete traces min(c, rho) instead of min(1, rho)",
    ),
    Mutant(
        "M05",
        "sb3_acer/acer.py",
        "batches = [self.replay_buffer.latest(self.n_steps, env)]",
        "batches = [self.replay_buffer.sample(batch_size, env, self.n_steps)]",
        "the on-policy segment replaced by a replayed one",
    ),
    Mutant(
        "M06",
        "sb3_acer/acer.py",
        "k = distribution.kl_gradient(average_stats, phi)",
        "k = distribution.kl_gradient(phi, average_stats)",
        "KL arguments swapped in k",
    ),
    Mutant(
        "M07",
        "sb3_acer/acer.py",
        "z = trust_region_projection(g, k, self.trust_region_delta)",
        "z = trust_region_projection(g, -k, self.trust_region_delta)",
        "the sign of k flipped",
    ),
    Mutant(
        "M08",
        "sb3_acer/acer.py",
        "        self.policy.update_average(self.average_decay)\n",
        "",
        "the average network never updated",
    ),
    Mutant(
        "M09",
        "sb3_acer/acer.py",
        "g = terms.surrogate_grad + self.ent_coef * distribution.entropy_gradient(phi)",
        "g = terms.surrogate_grad",
        "the entropy term does not reach g",
    ),
    Mutant(
        "M10",
        "sb3_acer/terms.py",
        "return next_values * (1.0 - batch.terminated)",
        "return next_values * (1.0 - episode_ends(batch))",
        "truncations bootstrap 0 instead of V of the terminal observation",
    ),
    Mutant(
        "M11",
        "sb3_acer/terms.py",
        "    ends = episode_ends(batch)\n",
        "    ends = batch.terminated\n",
        "continuous traces not cut at truncations",
    ),
    Mutant(
        "M12",
        "sb3_acer/acer.py",
        "[-z / n_rows, None]",
        "[z / n_rows, None]",
        "the policy step back-propagated with the wrong sign",
    ),
    Mutant(
        "M13",
        "sb3_acer/acer.py",
        "[stats, self.q_coef * critic_loss]",
        "[stats, critic_loss]",
        "q_coef dropped from the critic loss",
    ),
    Mutant(
        "M14",
        "sb3_acer/terms.py",
        "        behaviour_log_prob_sampled,\n",
        "        log_prob_sampled,\n",
        "eq. 16: rho' of the sampled action taken as 1",
    ),
    Mutant(
        "M15",
        "sb3_acer/terms.py",
        "next_values = th.cat([values[1:], bootstrap_values.unsqueeze(0)], dim=0)",
        "next_values = th.cat([values[:-1], bootstrap_values.unsqueeze(0)], dim=0)",
        "V(x_{t+1}) off by one step",
    ),
    Mutant(
        "M16",
        "sb3_acer/terms.py",
        "value_target = (th.clamp(ratio, max=1.0) * (q_ret - q_taken) + values).detach()",
        "value_target = th.clamp(ratio, max=1.0) * (q_ret - q_taken) + values",
        "eq. 14: the value target not detached (the V loss pulls on Q~ and on its own target)",
    ),
    Mutant(
        "M17",
        "sb3_acer/acer.py",
        "return self.policy.unscale_action(clipped).astype(self.action_space.dtype), buffer_actions",
        "return self.policy.unscale_action(clipped).astype(self.action_space.dtype), clipped",
        "the replay stores the clipped action, not the sample whose density mu is",
    ),
    Mutant(
        "M18",
        "sb3_acer/acer.py",
        "k = distribution.kl_gradient(average_stats, phi)  # (T * B, p)",
        "k = distribution.kl_gradient(phi.clone(), phi)  # (T * B, p)",
        "k taken against the online policy itself instead of the average network",
    ),
    Mutant(
        "M36",
        "sb3_acer/terms.py",
        "    traces = retrace_traces(log_ratio, distribution.action_dim).view(n_steps, n_seg)\n",
        "    traces = retrace_traces(th.log(ratio), distribution.action_dim).view(n_steps, n_seg)\n",
        "continuous traces fed the clamped ratio (the trace floor, wired in train())",
    ),
    # ---------------------------------------------------------------- targets.py
    Mutant(
        "M19",
        "sb3_acer/targets.py",
        "return th.exp(th.clamp(log_ratio / action_dim, max=0.0))",
        "return th.exp(th.clamp(log_ratio.clamp(min=-LOG_RATIO_CLAMP) / action_dim, max=0.0))",
        "the trace floor: traces from the clamped log-ratio",
    ),
    Mutant(
        "M20",
        "sb3_acer/targets.py",
        "corrections.append(th.addcmul(offsets[step], factors[step], corrections[-1]))",
        "corrections.append(th.addcmul(offsets[step - 1], factors[step - 1], corrections[-1]))",
        "Retrace recursion: trace of step t instead of t + 1",
    ),
    Mutant(
        "M21",
        "sb3_acer/targets.py",
        "continues = gamma * (1.0 - ends)  # (T, B)",
        "continues = gamma * th.ones_like(ends)  # (T, B)",
        "Retrace: corrections not cut at episode ends",
    ),
    Mutant(
        "M58",
        "sb3_acer/targets.py",
        "th.cat([traces, th.ones_like(traces)], dim=1),",
        "th.cat([traces, traces], dim=1),",
        "eq. 21: Q_opc computed with the Retrace traces instead of unit traces",
    ),
    # ---------------------------------------------------------------- surrogates.py
    Mutant(
        "M22",
        "sb3_acer/surrogates.py",
        "correction_grad = th.clamp(1.0 - truncation_clip / ratios, min=0.0) * probs * (q_values - values)",
        "correction_grad = th.clamp(1.0 - truncation_clip / ratios, min=0.0) * (q_values - values)",
        "eq. 9: pi(a) dropped from the exact-sum bias correction",
    ),
    Mutant(
        "M23",
        "sb3_acer/distributions.py",
        "return log_prob_grad - F.softmax(stats, dim=-1) * log_prob_grad.sum(dim=-1, keepdim=True)",
        "return log_prob_grad",
        "the chain rule through log_softmax dropped from g",
    ),
    Mutant(
        "M24",
        "sb3_acer/surrogates.py",
        "sampled_coef = th.clamp(1.0 - truncation_clip / ratio_sampled, min=0.0) * (q_sampled.detach() - values)",
        "sampled_coef = th.clamp(1.0 - truncation_clip / ratio_sampled, min=0.0) * (q_opc.detach() - values)",
        "eq. 16: the bias correction uses Q_opc of a_t instead of Q~ of the sampled action",
    ),
    Mutant(
        "M25",
        "sb3_acer/surrogates.py",
        "sampled_coef = th.clamp(1.0 - truncation_clip / ratio_sampled, min=0.0) * (q_sampled.detach() - values)",
        "sampled_coef = th.clamp(1.0 - ratio_sampled / truncation_clip, min=0.0) * (q_sampled.detach() - values)",
        "eq. 16: [1 - c / rho']_+ inverted",
    ),
    Mutant(
        "M44",
        "sb3_acer/distributions.py",
        "return self._stats_gradient(stats, scaled * th.exp(-log_std), scaled**2 - 1.0)",
        "return self._stats_gradient(stats, scaled * th.exp(-log_std), scaled**2)",
        "Gaussian grad log pi w.r.t. the log-std without its -1",
    ),
    Mutant(
        "M45",
        "sb3_acer/surrogates.py",
        "taken_coef = truncated_weight * (q_opc.detach() - values)  # d truncated / d log pi(a_t), (N,)",
        "taken_coef = (q_opc.detach() - values)  # d truncated / d log pi(a_t), (N,)",
        "eq. 16: the truncated weight min(c, rho) dropped from the continuous gradient",
    ),
    Mutant(
        "M46",
        "sb3_acer/acer.py",
        "return z, (g != z).any(dim=-1)",
        "return z, (g == z).any(dim=-1)",
        "the trust-region diagnostic counts the states where it does not bind",
    ),
    Mutant(
        "M47",
        "sb3_acer/trust_region.py",
        "k = -th.exp(th.clamp(log_p_avg - log_p, max=bound))",
        "k = th.exp(th.clamp(log_p_avg - log_p, max=bound))",
        "trust region on probabilities: the sign of k = -pi_avg / pi flipped",
    ),
    Mutant(
        "M48",
        "sb3_acer/acer.py",
        "log_prob_grad = terms.log_prob_grad + self.ent_coef * distribution.entropy_log_prob_gradient(phi)",
        "log_prob_grad = terms.log_prob_grad",
        "trust region on probabilities: the entropy bonus does not reach the projected gradient",
    ),
    Mutant(
        "M49",
        "sb3_acer/trust_region.py",
        "logits_step = probs * z - probs * (probs * z).sum(dim=-1, keepdim=True)",
        "logits_step = probs * z",
        "trust region on probabilities: the step not carried back through the softmax",
    ),
    Mutant(
        "M50",
        "sb3_acer/distributions.py",
        "return -log_probs.exp() * (log_probs + 1.0)",
        "return -log_probs.exp() * log_probs",
        "the entropy's gradient w.r.t. log pi without its -pi term",
    ),
    Mutant(
        "M51",
        "sb3_acer/acer.py",
        "            return self._project_probabilities(g, terms, phi, average_stats)",
        "            return self._project_statistics(g, terms, phi, average_stats)",
        "trust_region_space='probabilities' projects on the logits",
    ),
    Mutant(
        "M52",
        "sb3_acer/acer.py",
        "        if not self.trust_region:  # the step is g itself; it never binds\n",
        "        if False:  # the step is g itself; it never binds\n",
        "trust_region=False still projects",
    ),
    # ---------------------------------------------------------------- policies.py, critics.py, distributions.py
    Mutant(
        "M26",
        "sb3_acer/critics.py",
        "q_tilde = values + advantages[:n_actions] - advantages[n_actions:].mean(dim=0)",
        "q_tilde = values + advantages[:n_actions]",
        "stochastic dueling network: the sampled mean of A not subtracted",
    ),
    Mutant(
        "M27",
        "sb3_acer/distributions.py",
        "mean_grad = (mean - mean_avg) * inv_var",
        "mean_grad = (mean_avg - mean) * inv_var",
        "Gaussian k: wrong sign w.r.t. the mean",
    ),
    Mutant(
        "M28",
        "sb3_acer/policies.py",
        "th._foreach_lerp_(average, online, 1.0 - decay)",
        "th._foreach_lerp_(average, online, decay)",
        "Polyak weights swapped (alpha for 1 - alpha)",
    ),
    Mutant(
        "M29",
        "sb3_acer/distributions.py",
        "return -probs * (log_probs + entropy)",
        "return probs * (log_probs + entropy)",
        "entropy gradient with the wrong sign",
    ),
    Mutant(
        "M30",
        "sb3_acer/critics.py",
        "all_actions = th.cat([actions, samples], dim=0).clamp(-1.0, 1.0)",
        "all_actions = th.cat([actions, samples], dim=0)",
        "the critic sees the unclipped action",
    ),
    Mutant(
        "M56",
        "sb3_acer/critics.py",
        "F.linear(latent_vf, first.weight[:, :latent_dim], first.bias)",
        "F.linear(latent_vf, first.weight[:, :latent_dim])",
        "stochastic dueling network: the split first layer of A loses its bias",
    ),
    Mutant(
        "M57",
        "sb3_acer/critics.py",
        "F.linear(actions, first.weight[:, latent_dim:])",
        "F.linear(actions, first.weight[:, latent_dim - 1 : -1])",
        "stochastic dueling network: the action part of the split first layer reads the wrong weight columns",
    ),
    # ---------------------------------------------------------------- buffers.py
    Mutant(
        "M31",
        "sb3_acer/buffers.py",
        "starts = np.full(self.n_envs, (self.pos - n_steps) % self.buffer_size)",
        "starts = np.full(self.n_envs, (self.pos - n_steps - 1) % self.buffer_size)",
        "the on-policy segment off by one step",
    ),
    Mutant(
        "M32",
        "sb3_acer/buffers.py",
        "next_rows = np.where(follows_newest, last_rows, (last_rows + 1) % self.buffer_size)",
        "next_rows = np.where(follows_newest, last_rows, last_rows % self.buffer_size)",
        "the bootstrap observation is the last step's own",
    ),
    Mutant(
        "M33",
        "sb3_acer/buffers.py",
        "truncated_index=self._as_tensor(trunc_t * n_seg + trunc_b),",
        "truncated_index=self._as_tensor(trunc_b * n_steps + trunc_t),",
        "terminal observations put at the wrong (batch-major) rows",
    ),
    Mutant(
        "M34",
        "sb3_acer/buffers.py",
        "        self.terminated[row] = done & ~truncated\n",
        "        self.terminated[row] = done\n",
        "truncations stored as terminations too",
    ),
    # ---------------------------------------------------------------- recurrent.py, the LSTM wiring
    Mutant(
        "M37",
        "sb3_acer/recurrent.py",
        "        output, state = lstm(features[step : step + 1], (state[0] * keep, state[1] * keep))\n",
        "        output, state = lstm(features[step : step + 1], state)\n",
        "LSTM state not reset at episode starts inside a segment",
    ),
    Mutant(
        "M38",
        "sb3_acer/acer.py",
        "        self._last_lstm_input = self.policy.state_to_stored(state_in).cpu().numpy()",
        "        self._last_lstm_input = self.policy.state_to_stored(self._lstm_states).cpu().numpy()",
        "the replay stores the state after the step instead of the state it was acted from",
    ),
    Mutant(
        "M39",
        "sb3_acer/recurrent.py",
        "            state = self._window_start_state(average.lstm, average.features_extractor, batch)",
        "            state = self._window_start_state(self.lstm, self.features_extractor, batch)",
        "the average network burns in with the online weights",
    ),
    Mutant(
        "M40",
        "sb3_acer/recurrent.py",
        "outputs, _, _ = unroll(average.lstm, features.view(n_steps, n_seg, -1)",
        "outputs, _, _ = unroll(self.lstm, features.view(n_steps, n_seg, -1)",
        "the KL target unrolled with the online LSTM instead of the average network's own",
    ),
    Mutant(
        "M41",
        "sb3_acer/buffers.py",
        "        episode_starts[1:] = ended[:-1]",
        "        episode_starts[1:] = ended[1:]",
        "episode starts of a replayed window off by one step",
    ),
    Mutant(
        "M42",
        "sb3_acer/recurrent.py",
        "                _, state, _ = unroll(lstm, features, batch.episode_starts[:n_burn_in], state)",
        "                pass",
        "the burn-in steps ignored (the stored state of the window's first step used for the segment)",
    ),
    Mutant(
        "M43",
        "sb3_acer/acer.py",
        "        self._episode_starts = np.asarray(dones, dtype=np.float32)",
        "        self._episode_starts = np.zeros_like(np.asarray(dones, dtype=np.float32))",
        "acting never resets the LSTM state at episode starts",
    ),
    Mutant(
        "M35",
        "sb3_acer/policies.py",
        "        return super().train(False)\n",
        "        return super().train(mode)\n",
        "the average network follows the policy into training mode (dropout in the KL target)",
    ),
    Mutant(
        "M53",
        "sb3_acer/policies.py",
        "        return stats_all, latent_all, self._average_statistics(segment)",
        "        return stats_all, latent_all, self._statistics(segment)[0].detach()",
        "the shared-preprocessing pass takes phi_avg from the online network",
    ),
    Mutant(
        "M54",
        "sb3_acer/policies.py",
        "        segment = batch._replace(observations=preprocessed).segment_observations  # the first T * B rows",
        "        segment = batch._replace(observations=preprocessed[-batch.n_rows :]).segment_observations",
        "phi_avg of the wrong rows (the last T * B rows: bootstrap and terminal observations among them)",
    ),
    Mutant(
        "M55",
        "sb3_acer/recurrent.py",
        "        return *self.batch_statistics(batch), self.batch_average_statistics(batch)",
        "        return super().batch_statistics_and_average(batch)",
        "recurrent policies train through the feedforward pass (no LSTM over the segment)",
    ),
    # ---------------------------------------------------------------- k draws of a' for the bias correction
    Mutant(
        "M59",
        "sb3_acer/surrogates.py",
        "correction_grad = (sampled_coef.unsqueeze(-1) * log_prob_grad_sampled).mean(dim=0)  # (k, N, p) -> (N, p)",
        "correction_grad = (sampled_coef.unsqueeze(-1) * log_prob_grad_sampled)[0]  # (k, N, p) -> (N, p)",
        "eq. 16 with k draws of a': the gradient of the first draw instead of the mean over the k",
    ),
    Mutant(
        "M60",
        "sb3_acer/terms.py",
        "q_taken, q_sampled = q_tilde[0], q_tilde[1:]  # (T * B,), (k, T * B)",
        "q_taken, q_sampled = q_tilde[0], q_tilde[1:2]  # (T * B,), (k, T * B)",
        "eq. 16 with k draws of a': every draw weighted with Q~ of the first",
    ),
    # ---------------------------------------------------------------- random_shift: DrQ's augmentation of the replay
    Mutant(
        "M61",
        "sb3_acer/augmentation.py",
        "    if pad == 0:\n        return batch",
        "    if pad >= 0:\n        return batch",
        "random_shift set but the replayed segments reach the networks unshifted",
    ),
    Mutant(
        "M62",
        "sb3_acer/acer.py",
        "batches = [self.replay_buffer.latest(self.n_steps, env)]",
        "batches = [shift_batch(self.replay_buffer.latest(self.n_steps, env), self._image_layout, self.random_shift)]",
        "the on-policy segment shifted too (its rho is no longer 1)",
    ),
    Mutant(
        "M63",
        "sb3_acer/augmentation.py",
        "        burn_in_observations=None if burn_in is None else shift_observations(burn_in, layout, pad),",
        "        burn_in_observations=burn_in,",
        "the LSTM burn-in steps of a replayed segment unshifted while its segment steps are shifted",
    ),
    Mutant(
        "M64",
        "sb3_acer/augmentation.py",
        "    cols = (th.arange(width, device=images.device) + shifts[:, 1:]).clamp(0, width - 1)  # (N, W)",
        "    cols = (th.arange(width, device=images.device) + shifts[:, :1]).clamp(0, width - 1)  # (N, W)",
        "the row offset used for the columns too (shifts only along the diagonal)",
    ),
    Mutant(
        "M65",
        "sb3_acer/augmentation.py",
        "    return th.randint(-pad, pad + 1, (n_images, 2), device=device)",
        "    return th.randint(-pad, pad, (n_images, 2), device=device)",
        "offsets drawn from [-pad, pad - 1]: the shift is biased",
    ),
    Mutant(
        "M66",
        "sb3_acer/policies.py",
        "            latent_vf = self.mlp_extractor.forward_critic(self.vf_features_extractor(preprocessed))",
        "            latent_vf = self.mlp_extractor.forward_critic(features)",
        "share_features_extractor=False: the critic reads the policy's features (its own extractor is never used)",
    ),
    Mutant(
        "M67",
        "sb3_acer/policies.py",
        "                share_features_extractor=self.share_features_extractor,\n",
        "",
        "share_features_extractor is not saved: a loaded model shares the extractor again",
    ),
    # ---------------------------------------------------------------- target_kl: the limit on one train() call
    Mutant(
        "M68",
        "sb3_acer/acer.py",
        "            if self.target_kl is not None and kl_to_behaviour > 1.5 * self.target_kl:\n                break\n",
        "            if self.target_kl is not None and kl_to_behaviour > 1.5 * self.target_kl:\n                pass\n",
        "target_kl never stops the replayed updates",
    ),
    Mutant(
        "M69",
        "sb3_acer/acer.py",
        "kl_to_behaviour > 1.5 * self.target_kl",
        "kl_to_behaviour > self.target_kl",
        "target_kl: the limit is target_kl itself, not SB3 PPO's 1.5 target_kl",
    ),
    Mutant(
        "M70",
        "sb3_acer/acer.py",
        "            kl_to_behaviour = self._kl_to_behaviour(latest)",
        "            kl_to_behaviour = self._kl_to_behaviour(batch)",
        "target_kl: the KL measured on the batch just used (a replayed one: its mu is an older policy)",
    ),
    Mutant(
        "M71",
        "sb3_acer/distributions.py",
        "return (behaviour_stats.exp() * (behaviour_stats - F.log_softmax(stats, dim=-1))).sum(dim=-1)",
        "return (F.softmax(stats, dim=-1) * (F.log_softmax(stats, dim=-1) - behaviour_stats)).sum(dim=-1)",
        "Categorical behaviour_kl: KL[pi || mu] instead of KL[mu || pi]",
    ),
    Mutant(
        "M72",
        "sb3_acer/distributions.py",
        "return _gaussian_kl(behaviour_mean, behaviour_log_std, *self.mean_log_std(stats))",
        "return _gaussian_kl(*self.mean_log_std(stats), behaviour_mean, behaviour_log_std)",
        "Gaussian behaviour_kl: KL[pi || mu] instead of KL[mu || pi]",
    ),
    Mutant(
        "M73",
        "sb3_acer/acer.py",
        "            behaviour_stats = latest.behaviour_stats.reshape(latest.n_rows, -1)",
        "            behaviour_stats = latest.behaviour_stats.transpose(0, 1).reshape(latest.n_rows, -1)",
        "target_kl: mu of the segment read env-major against pi's step-major rows",
    ),
    Mutant(
        "M74",
        "sb3_acer/acer.py",
        "        self.policy.set_training_mode(False)  # a measurement: no dropout, no update of batch-norm statistics",
        "        pass",
        "target_kl: the KL measured in training mode (each measurement steps batch-norm running statistics)",
    ),
    Mutant(
        "M75",
        "sb3_acer/acer.py",
        "        self.policy.set_training_mode(True)\n        return float(kl.mean())",
        "        return float(kl.mean())",
        "target_kl: the policy left in eval mode after the measurement (later updates do not train batch norm)",
    ),
]


def _copy_tree(dest: Path) -> None:
    for name in ("sb3_acer", "tests", "hyperparams", "scripts"):
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)


def _run(args: list[str], cwd: Path, timeout: int) -> tuple[bool, str]:
    env = {**os.environ, "PYTHONPATH": str(cwd), "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    try:
        proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, "TIMEOUT"
    return proc.returncode == 0, proc.stdout + proc.stderr


def _first_failure(output: str) -> str:
    match = re.search(r"^FAILED (\S+)", output, flags=re.MULTILINE) or re.search(r"^ERROR (\S+)", output, flags=re.MULTILINE)
    return match.group(1) if match else ("timeout" if output == "TIMEOUT" else "(exit code only)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", default=None, help="names of the mutants to run (default: all)")
    parser.add_argument("--report", type=Path, default=ROOT / "docs" / "mutation_report.md")
    parser.add_argument("--workers", type=int, default=2, help="pytest-xdist workers for the full-suite stage")
    args = parser.parse_args()
    mutants = [m for m in MUTANTS if args.only is None or m.name in args.only]
    if args.only and len(mutants) != len(args.only):
        raise ValueError(f"unknown mutants in --only {args.only}: known {[m.name for m in MUTANTS]}")
    pytest = [sys.executable, "-m", "pytest", "-x", "-q", "-rfE", "-p", "no:cacheprovider", "--timeout", "300"]
    results = []
    with tempfile.TemporaryDirectory(prefix="acer-mutation-") as tmp:
        work = Path(tmp)
        _copy_tree(work)
        ok, out = _run([sys.executable, "-c", "import sb3_acer; print(sb3_acer.__file__)"], work, 60)
        if not ok or not out.strip().startswith(str(work)):
            raise RuntimeError(f"the copy's sb3_acer is not the one imported: {out}")
        ok, out = _run([*pytest, "tests", "-n", str(args.workers)], work, 1200)
        if not ok:  # a mutant must be caught by the tests, not by a suite that already fails
            print(out)
            raise RuntimeError(f"the fast suite fails without any mutant: {_first_failure(out)}")
        for mutant in mutants:
            target = work / mutant.path
            source = target.read_text()  # the copy's own file: the working tree may change while the check runs
            n_found = source.count(mutant.original)
            if n_found != 1:
                raise ValueError(f"{mutant.name}: the original text occurs {n_found} times in {mutant.path}, not once")
            target.write_text(source.replace(mutant.original, mutant.mutated))
            start = time.perf_counter()
            caught, out = _run([*pytest, *FIRST_STAGE], work, 600)
            stage = "wiring tests"
            if caught:  # the wiring tests passed: the whole fast suite
                caught, out = _run([*pytest, "tests", "-n", str(args.workers)], work, 1200)
                stage = "fast suite"
            killed = not caught
            by = _first_failure(out) if killed else "-"
            results.append((mutant, killed, stage, by, time.perf_counter() - start))
            print(f"{mutant.name} {'caught' if killed else 'SURVIVED'} ({stage}: {by}) {mutant.description}", flush=True)
            target.write_text(source)
    lines = [
        "# Mutation check of the update's wiring",
        "",
        "`python scripts/mutation_check.py` (or `make mutation`) plants each breakage below, one at a time, in a copy of",
        "the package, runs `tests/test_wiring.py`, `tests/test_recurrent.py`, `tests/test_augmentation.py` and",
        "`tests/test_target_kl.py` and, if they",
        "pass, the whole fast suite.",
        "A mutant is caught when a test",
        "fails; the first failing test is named.",
        "",
        "| mutant | file | breakage | caught | by |",
        "| --- | --- | --- | --- | --- |",
    ]
    for mutant, killed, _, by, _ in results:
        lines.append(f"| {mutant.name} | `{mutant.path}` | {mutant.description} | {'yes' if killed else '**no**'} | `{by}` |")
    n_caught = sum(killed for _, killed, *_ in results)
    lines += ["", f"{n_caught} of {len(results)} mutants caught.", ""]
    if args.only is None:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text("\n".join(lines))
        print(f"report: {args.report}")
    print(f"{n_caught} of {len(results)} mutants caught")
    return 0 if n_caught == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())

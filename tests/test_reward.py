"""Property tests of the stage-reward maths (stagegym.reward)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from stagegym.reward import (
    MAX_BETA,
    RewardConfig,
    SampleBuffer,
    StageDiscriminators,
    check_beta,
    dense_reward,
    max_stage_labels,
    stage_targets,
)
from stagegym.reward.discriminators import bootstrapped_targets, potential_shaped_reward

_stages = st.integers(1, 5)


@st.composite
def trajectories(draw: st.DrawFn, batch: bool = False) -> tuple[np.ndarray, int]:
    n = draw(_stages)
    shape = (
        (draw(st.integers(1, 4)), draw(st.integers(1, 30)))
        if batch
        else (draw(st.integers(1, 60)),)
    )
    rewards = draw(hnp.arrays(np.int64, shape, elements=st.integers(0, n)))
    return rewards, n


def _reverse_running_max(rewards: np.ndarray) -> np.ndarray:
    """The definition, written as plainly as possible: s_t = max_{t' >= t} r_t'."""
    return np.array([max(rewards[t:]) for t in range(len(rewards))])


@given(trajectories())
def test_labels_are_the_reverse_running_max(case: tuple[np.ndarray, int]) -> None:
    rewards, _ = case
    labels = max_stage_labels(rewards)
    np.testing.assert_array_equal(labels, _reverse_running_max(rewards))
    assert labels.dtype == rewards.dtype
    assert np.all(np.diff(labels) <= 0)  # never increases
    assert np.all(labels >= rewards)


@given(trajectories(batch=True))
def test_batched_labels_are_rowwise_and_match_torch(case: tuple[np.ndarray, int]) -> None:
    rewards, _ = case
    labels = max_stage_labels(rewards)
    for row, label_row in zip(rewards, labels, strict=True):
        np.testing.assert_array_equal(label_row, _reverse_running_max(row))
    np.testing.assert_array_equal(max_stage_labels(torch.from_numpy(rewards)).numpy(), labels)


def test_right_padding_does_not_change_labels() -> None:
    short = np.array([0, 2, 1])
    padded = np.array([[0, 2, 1, 0, 0], [1, 1, 0, 0, 0]])
    np.testing.assert_array_equal(max_stage_labels(padded)[0, :3], max_stage_labels(short))


def test_labels_reject_a_scalar() -> None:
    with pytest.raises(ValueError, match="time axis"):
        max_stage_labels(np.array(1))


@settings(max_examples=200)
@given(
    st.integers(1, 5).flatmap(
        lambda n: st.tuples(
            st.just(n),
            hnp.arrays(np.int64, st.integers(1, 40), elements=st.integers(0, n)),
        )
    ),
    st.floats(0.0, MAX_BETA),
    st.data(),
)
def test_dense_reward_stays_in_its_stage_band(case, beta: float, data: st.DataObject) -> None:
    n, stage = case
    logits = data.draw(
        hnp.arrays(
            np.float64,
            stage.shape,
            elements=st.floats(allow_nan=False, width=32),
        )
    )
    reward = dense_reward(stage, logits, n, beta)
    below = stage < n
    assert np.all(reward[below] >= stage[below] - beta)
    assert np.all(reward[below] <= stage[below] + beta)
    assert np.all(reward[~below] == n)  # exactly N at success
    # bands never overlap: a later stage always pays at least as much
    for k in np.unique(stage):
        if np.any(stage > k):
            assert reward[stage == k].max() < reward[stage > k].min()
    torch_reward = dense_reward(torch.from_numpy(stage), torch.from_numpy(logits), n, beta)
    np.testing.assert_allclose(torch_reward.numpy(), reward, rtol=1e-12, atol=1e-12)


@settings(max_examples=100)
@given(
    st.integers(1, 4).flatmap(
        lambda n: st.tuples(
            st.just(n), hnp.arrays(np.int64, st.integers(2, 30), elements=st.integers(0, n))
        )
    ),
    st.floats(0.0, MAX_BETA),
    st.floats(0.5, 1.0),
    st.data(),
)
def test_a_potential_term_telescopes_along_a_trajectory(
    case, beta: float, discount: float, data: st.DataObject
) -> None:
    """Summed along a path, the shaped reward is the stage reward's discounted sum plus the
    end state's discounted potential minus the start state's: no state pays per step."""
    n, stages = case  # stages[t]: the stage of state t; the step t -> t + 1 reaches stages[t + 1]
    logits = data.draw(
        hnp.arrays(np.float64, stages.shape, elements=st.floats(-30, 30, allow_nan=False))
    )
    shaped = potential_shaped_reward(
        stages[:-1], logits[:-1], stages[1:], logits[1:], n, beta, discount
    )
    phi = dense_reward(stages, logits, n, beta) - stages
    weights = discount ** np.arange(len(shaped))
    expected = (weights * stages[1:]).sum() + discount ** len(shaped) * phi[-1] - phi[0]
    np.testing.assert_allclose((weights * shaped).sum(), expected, rtol=1e-9, atol=1e-9)
    as_torch = [torch.from_numpy(x) for x in (stages[:-1], logits[:-1], stages[1:], logits[1:])]
    torch_shaped = potential_shaped_reward(*as_torch, n, beta, discount)
    np.testing.assert_allclose(torch_shaped.numpy(), shaped, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("beta", [0.34, 0.5, -0.1, 1.0])
def test_beta_above_a_third_is_refused(beta: float) -> None:
    with pytest.raises(ValueError, match=r"beta must be in \[0, 1/3\]"):
        dense_reward(np.array([0]), np.array([0.0]), 2, beta)
    with pytest.raises(ValueError, match="never overlap"):
        check_beta(beta)


def test_dense_reward_names_bad_stages_and_shapes() -> None:
    with pytest.raises(ValueError, match=r"\{0\.\.2\}"):
        dense_reward(np.array([3]), np.array([0.0]), 2)
    with pytest.raises(ValueError, match="same shape"):
        dense_reward(np.array([0, 1]), np.array([0.0]), 2)


def test_discriminator_loss_is_the_mean_over_present_stages() -> None:
    torch.manual_seed(0)
    disc = StageDiscriminators(feature_dim=3, num_stages=3)
    z = torch.randn(8, 3)
    stage = torch.tensor([0, 0, 0, 2, 2, 3, 3, 3])  # stage 1 absent, stage 3 = N has none
    label = torch.tensor([1, 0, 0, 3, 2, 3, 3, 3])
    every = disc.all_logits(z)
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    expected = (
        bce(every[:3, 0], torch.tensor([1.0, 0.0, 0.0]))
        + bce(every[3:5, 2], torch.tensor([1.0, 0.0]))
    ) / 2
    torch.testing.assert_close(disc.loss(z, stage, label), expected)
    # a boolean label is the target itself
    torch.testing.assert_close(disc.loss(z, stage, label > stage), expected)


def test_discriminator_loss_without_trainable_samples_is_zero_and_backpropagates() -> None:
    disc = StageDiscriminators(feature_dim=2, num_stages=2)
    z = torch.randn(4, 2, requires_grad=True)
    loss = disc.loss(z, torch.full((4,), 2), torch.full((4,), 2))
    assert float(loss.detach()) == 0.0
    loss.backward()


def test_logits_pick_each_samples_own_stage_and_zero_at_success() -> None:
    torch.manual_seed(1)
    disc = StageDiscriminators(feature_dim=4, num_stages=2, hidden_dim=32)
    assert disc.hidden_weight.shape == (2, 4, 32) and disc.out_weight.shape == (2, 32, 1)
    z = torch.randn(5, 4)
    stage = torch.tensor([0, 1, 2, 1, 0])
    every = disc.all_logits(z)
    picked = disc.logits(z, stage)
    torch.testing.assert_close(picked[[0, 4]], every[[0, 4], 0])
    torch.testing.assert_close(picked[[1, 3]], every[[1, 3], 1])
    assert float(picked[2].detach()) == 0.0
    with pytest.raises(ValueError, match="features of size 4"):
        disc.logits(torch.randn(5, 3), stage)


def test_discriminators_are_independent_per_stage_mlps() -> None:
    # the stacked parameters are N independent Linear -> sigmoid -> Linear MLPs, drawn as
    # N separate nn.Linear pairs were
    torch.manual_seed(3)
    per_stage = [torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.Sigmoid(),
                                     torch.nn.Linear(8, 1)) for _ in range(3)]  # fmt: skip
    torch.manual_seed(3)
    disc = StageDiscriminators(feature_dim=5, num_stages=3, hidden_dim=8)
    z = torch.randn(7, 5)
    expected = torch.cat([net(z) for net in per_stage], dim=-1)
    torch.testing.assert_close(disc.all_logits(z), expected)
    assert set(disc.state_dict()) == {"hidden_weight", "hidden_bias", "out_weight", "out_bias"}


def test_deeper_discriminators_are_independent_per_stage_mlps() -> None:
    disc = StageDiscriminators(5, 3, hidden_dim=8, activation=torch.nn.ReLU, num_layers=3)
    z = torch.randn(7, 5)
    for k in range(3):
        h = torch.relu(z @ disc.hidden_weight[k] + disc.hidden_bias[k])
        for layer in range(2):
            h = torch.relu(h @ disc.inner_weight[layer, k] + disc.inner_bias[layer, k])
        expected = (h @ disc.out_weight[k] + disc.out_bias[k])[:, 0]
        torch.testing.assert_close(disc.all_logits(z)[:, k], expected)
    with pytest.raises(ValueError, match="num_layers"):
        StageDiscriminators(5, 3, num_layers=0)


def test_a_soft_target_trains_towards_its_probability() -> None:
    torch.manual_seed(0)
    disc = StageDiscriminators(feature_dim=1, num_stages=1)
    z = torch.zeros(64, 1)
    stage = torch.zeros(64, dtype=torch.long)
    target = torch.full((64,), 0.25)
    opt = torch.optim.Adam(disc.parameters(), lr=5e-2)
    for _ in range(300):
        opt.zero_grad()
        disc.loss(z, stage, target).backward()
        opt.step()
    assert abs(float(torch.sigmoid(disc.logits(z[:1], stage[:1]))) - 0.25) < 0.02


def test_discriminators_learn_a_separable_problem() -> None:
    torch.manual_seed(0)
    disc = StageDiscriminators(feature_dim=2, num_stages=1)
    z = torch.randn(256, 2)
    stage = torch.zeros(256, dtype=torch.long)
    label = (z[:, 0] > 0).long()  # leaves stage 0 iff the first feature is positive
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    for _ in range(300):
        opt.zero_grad()
        disc.loss(z, stage, label).backward()
        opt.step()
    accuracy = ((disc.logits(z, stage) > 0).long() == label).float().mean()
    assert accuracy > 0.95


def test_neighbour_targets_lend_only_within_a_stage_and_keep_positives() -> None:
    from stagegym.reward.discriminators import neighbour_targets

    z = torch.tensor([[0.0, 0.0], [0.0, 0.2], [3.0, 3.0], [0.0, 0.1], [0.0, 0.0]])
    stage = torch.tensor([0, 0, 0, 0, 1])
    target = torch.tensor([0.5, 0.0, 0.0, 0.9, 0.0])
    lent = neighbour_targets(z, stage, target, radius=0.5)
    assert lent[0] == 0.5 and lent[3] == pytest.approx(0.9)  # positives are kept
    # the near state takes the best of target * kernel: 0.9 * exp(-0.01 / 1.0) beats 0.5
    assert float(lent[1]) == pytest.approx(0.9 * np.exp(-0.01 / (2 * 0.25 * 2)), rel=1e-5)
    assert float(lent[2]) < 1e-3  # far from every passing state
    assert lent[4] == 0.0  # no passing state of stage 1
    assert torch.equal(neighbour_targets(z, stage, target, radius=0.0), target)
    # maximum stage labels are read as the loss reads them (label > stage)
    labels = torch.tensor([1, 0, 0, 1, 1])
    as_labels = neighbour_targets(z, stage, labels, radius=0.5)
    assert torch.equal(as_labels, neighbour_targets(z, stage, labels > stage, radius=0.5))
    # any batch shape: (H, B) in, (H, B) out, the same figures as flattened
    shaped = neighbour_targets(z[:4].reshape(2, 2, 2), stage[:4].reshape(2, 2),
                               target[:4].reshape(2, 2), radius=0.5)  # fmt: skip
    assert torch.allclose(shaped.flatten(), lent[:4])


def test_neighbour_targets_pass_no_gradient_to_the_features() -> None:
    from stagegym.reward.discriminators import neighbour_targets

    z = torch.randn(6, 3, requires_grad=True)
    lent = neighbour_targets(z, torch.zeros(6, dtype=torch.long), torch.rand(6).round(), 0.4)
    assert not lent.requires_grad


def test_the_learner_lends_targets_by_default_and_the_radius_is_checked() -> None:
    assert RewardConfig().neighbour_radius == 0.4
    with pytest.raises(ValueError, match="neighbour_radius must be >= 0"):
        RewardConfig(neighbour_radius=-1.0)


@given(trajectories(), st.floats(0.5, 1.0))
@settings(max_examples=50, deadline=None)
def test_bootstrapped_targets_have_the_progress_targets_as_fixed_point(case, discount) -> None:
    # exact next-state estimates reproduce the stored targets wherever the trajectory goes
    # on to pass its stage (the others bootstrap from what they lead to, not from 0)
    rewards, _ = case
    stored = torch.as_tensor(stage_targets(rewards, discount=discount))
    stage = torch.as_tensor(rewards)
    following = torch.cat([stage[1:], stage[-1:]])
    continues = torch.arange(len(stage)) < len(stage) - 1
    # the probability at t + 1 of stage r_t's discriminator, when r_{t+1} == r_t
    next_probability = torch.cat([stored[1:], stored[-1:]])
    got = bootstrapped_targets(stage, following, continues, stored, next_probability, discount)
    # passing without first falling back below the stage (a fall-back bootstraps to 0)
    change = [next((r for r in rewards[t + 1 :] if r != rewards[t]), rewards[t])
              for t in range(len(rewards))]  # fmt: skip
    passing = torch.as_tensor(np.array(change) > rewards)
    assert torch.allclose(got[passing], stored[passing])


def test_a_sample_buffer_links_each_sample_to_its_successor_through_wraps_and_copies() -> None:
    buffer = SampleBuffer({"x": ((1,), np.dtype(np.float32))}, capacity=5)
    for start in (0, 10, 20):  # three episodes of 3: the third wraps round the ring
        rows = np.arange(start, start + 3, dtype=np.float32).reshape(3, 1)
        buffer.add({"x": rows}, np.zeros(3, np.int64), np.zeros(3, np.float32))
    x = buffer.obs["x"][:, 0]
    *_, (following, _, continues) = buffer.take(np.arange(5), successors=True)
    pairs = zip(x, following["x"][:, 0], continues, strict=True)
    linked = {float(a): float(b) for a, b, linked_on in pairs if linked_on}
    # slots: 12 20 21 22 11; the second episode's first row was overwritten by the third's
    assert linked == {11.0: 12.0, 20.0: 21.0, 21.0: 22.0}
    copy = SampleBuffer({"x": ((1,), np.dtype(np.float32))}, capacity=5)
    copy.load_state(buffer.state())
    np.testing.assert_array_equal(copy.continues, buffer.continues)
    grown = copy.grown(8)
    assert grown.continues[: grown.size].sum() == buffer.continues.sum()

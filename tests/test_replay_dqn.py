"""Replay (it stores the raw and the stored reward it is given), MSR in the training step, and the
batched DQN family."""

import numpy as np
import pytest
import torch

from msr_tutorial.dqn import DQN, linear_epsilon, td_target
from msr_tutorial.msr import MSRTransform, msr_reward
from msr_tutorial.networks import QNetwork, Scratch, mlp_forward
from msr_tutorial.replay import Batch, ReplayBuffer
from msr_tutorial.rng import AgentRandom


def make_buffer(capacity=4, n=2):
    return ReplayBuffer(n, capacity, obs_dim=2)


def add(buf, t, raw, stored=None):
    obs = np.full((buf.n_agents, 2), t, np.float32)
    raw = np.asarray(raw, float)
    buf.add(obs, np.full(buf.n_agents, t % 4), raw, raw if stored is None else np.asarray(stored), obs + 1,
            np.zeros(buf.n_agents, bool))


def test_replay_stores_what_it_is_given_raw_beside_stored():
    buf = make_buffer()
    add(buf, 0, [10.0, 10.0], stored=[14.5, 10.0])
    assert buf.raw_reward[:, 0].tolist() == [10.0, 10.0] and buf.reward[:, 0].tolist() == [14.5, 10.0]
    assert isinstance(buf.sample(np.zeros((2, 1), np.int64)), Batch)


def test_replay_ring_wraps_and_samples_per_agent():
    buf = make_buffer(capacity=3)
    for t in range(5):
        add(buf, t, [0.1 * t, -0.1 * t])
    assert buf.size == 3 and buf.pos == 2
    assert sorted(buf.obs[0, :, 0].tolist()) == [2.0, 3.0, 4.0]
    obs, action, reward, next_obs, term = buf.sample(np.array([[0, 1], [2, 2]]))
    assert obs.shape == (2, 2, 2) and action.shape == reward.shape == term.shape == (2, 2)
    assert obs[1, 0, 0] == buf.obs[1, 2, 0] and np.all(next_obs == obs + 1)
    assert reward[1, 0] == buf.reward[1, 2]


@pytest.mark.parametrize("bad", [0, -1, True, 2.5])
def test_replay_rejects_bad_capacity(bad):
    with pytest.raises(ValueError, match="^capacity must be an integer >= 1"):
        make_buffer(capacity=bad)


def test_msr_transform_rewrites_saltations_and_resets_each_episode():
    msr = MSRTransform([True, False], 2.0)
    no = np.array([False, False])
    msr(np.array([1.0, 1.0]), no)
    stored, modified = msr(np.array([10.0, 10.0]), np.array([True, True]))
    assert modified.tolist() == [True, False]
    assert stored[0] == pytest.approx(msr_reward(10.0, 1.0, 2.0)) and stored[1] == 10.0
    stored, modified = msr(np.array([100.0, 100.0]), no)  # first step of a new episode: r_prev was reset
    assert not modified.any() and stored.tolist() == [100.0, 100.0]


def test_trainer_step_stores_msr_reward_and_terminal_ablation():
    """The loop applies MSR (and the terminal-scale ablation) before the buffer: with MSR off
    and terminal_scale 1.5, terminating transitions are stored × 1.5, all else raw; with both, the
    terminating rewards MSR stored are scaled."""
    from msr_tutorial.config import Config
    from msr_tutorial.train import Trainer

    for kwargs in ({"msr": True}, {"terminal_scale": 1.5}, {"msr": True, "terminal_scale": 1.5}):
        trainer = Trainer(Config(seeds=(0, 1), learning_starts=10**6, **kwargs))
        for _ in range(300):
            trainer.step()
        b = trainer.buffer
        raw, stored, term = b.raw_reward[:, :300], b.reward[:, :300], b.terminated[:, :300].astype(bool)
        assert term.any()
        if "msr" in kwargs and "terminal_scale" in kwargs:  # the ablation scales what MSR stored
            plain = Trainer(Config(seeds=(0, 1), learning_starts=10**6, msr=True))
            for _ in range(300):
                plain.step()
            np.testing.assert_array_equal(stored[term], np.float32(plain.buffer.reward[:, :300][term] * 1.5))
            np.testing.assert_array_equal(stored[~term], plain.buffer.reward[:, :300][~term])
        elif "msr" in kwargs:
            assert (raw != stored).any() and (raw[term] != stored[term]).any()
        else:
            np.testing.assert_array_equal(stored[term], np.float32(raw[term] * 1.5))
            np.testing.assert_array_equal(stored[~term], raw[~term])


def test_msr_on_one_kind_of_transition_and_the_reward_scale_ablation():
    """msr_on="steps" stores MSR's rewards on non-terminating transitions and the raw ones on
    terminating ones, "terminal" the reverse; reward_scale multiplies whatever is stored."""
    from msr_tutorial.config import Config
    from msr_tutorial.train import Trainer

    def buffer(**kwargs):
        trainer = Trainer(Config.for_env("uav", seeds=(0, 1), learning_starts=10**6, **kwargs))
        for _ in range(300):
            trainer.step()
        b = trainer.buffer
        return b.raw_reward[:, :300], b.reward[:, :300], b.terminated[:, :300].astype(bool), trainer

    raw, full, term, _ = buffer(msr=True)
    assert term.any() and (raw[term] != full[term]).any() and (raw[~term] != full[~term]).any()
    _, steps, _, trainer = buffer(msr=True, msr_on="steps")
    np.testing.assert_array_equal(steps[term], raw[term])
    np.testing.assert_array_equal(steps[~term], full[~term])
    _, terminal, _, _ = buffer(msr=True, msr_on="terminal")
    np.testing.assert_array_equal(terminal[term], full[term])
    np.testing.assert_array_equal(terminal[~term], raw[~term])
    _, scaled, _, _ = buffer(reward_scale=1.55)
    np.testing.assert_allclose(scaled, raw.astype(np.float64) * 1.55, rtol=1e-6)  # raw: rounded to float32 here
    with pytest.raises(ValueError, match="msr_on='steps' .* needs msr=True"):
        Config(msr_on="steps")


def test_td_targets_dqn_and_double():
    r = torch.tensor([[1.0, 1.0]])
    term = torch.tensor([[0.0, 1.0]])
    q_target = torch.tensor([[[1.0, 5.0], [1.0, 5.0]]])
    q_online = torch.tensor([[[3.0, 0.0], [3.0, 0.0]]])
    assert td_target(r, term, q_target, 0.5).tolist() == [[3.5, 1.0]]  # eq. 4: max of target net
    assert td_target(r, term, q_target, 0.5, q_online).tolist() == [[1.5, 1.0]]  # eq. 5: online picks a=0


def test_dueling_head_subtracts_mean_advantage():
    net = QNetwork([np.random.default_rng(0)], 2, 4, hidden=(8,), dueling=True)
    obs = torch.randn(1, 5, 2)
    hidden = torch.relu(torch.baddbmm(net.biases[0], obs, net.weights[0]))
    streams = torch.relu(torch.baddbmm(net.biases[1], hidden, net.weights[1]))
    value = torch.baddbmm(net.biases[2], streams, net.weights[2])[..., :1]
    assert net(obs).shape == (1, 5, 4)
    assert torch.allclose(net(obs).mean(-1, keepdim=True), value, atol=1e-6)


def test_dueling_streams_are_separate():
    """Two streams with a hidden layer each (Wang et al. 2016): V reads only its own hidden units,
    A only its own, and that stays so after training (the head's other blocks stay exactly 0)."""
    dqn = DQN("dueling", [0, 1], 2, 4, hidden=(16, 8), lr=1e-2)
    net = dqn.q_network
    assert [tuple(w.shape[1:]) for w in net.weights] == [(2, 16), (16, 8), (8, 16), (16, 5)]
    for _ in range(3):
        dqn.update(Batch(*batch(2)))
    head = net.weights[-1]
    assert torch.all(head[:, 8:, 0] == 0) and torch.all(head[:, :8, 1:] == 0)
    assert torch.all(head[:, :8, 0] != 0) and torch.all(head[:, 8:, 1:] != 0)
    # V (through h_V only) changes when an A-stream hidden unit is switched off? It must not.
    obs = torch.randn(2, 5, 2)
    h = torch.relu(torch.baddbmm(net.biases[1], torch.relu(torch.baddbmm(net.biases[0], obs, net.weights[0])),
                                 net.weights[1]))
    v = torch.baddbmm(net.biases[2], h, net.weights[2])[..., 0]
    h_cut = h.clone()
    h_cut[..., 8:] = 0
    assert torch.equal(torch.baddbmm(net.biases[2], h_cut, net.weights[2])[..., 0], v)


def autograd_loss_grad(net, obs, action, y, loss):
    """Reference gradient of Σ_agents mean_batch loss(Q(s, a) − y), by autograd through mlp_forward."""
    leaves = [p.detach().clone().requires_grad_() for pair in zip(net.weights, net.biases) for p in pair]
    q = mlp_forward(leaves[0::2], leaves[1::2], obs, net.head_mask).gather(-1, action.unsqueeze(-1)).squeeze(-1)
    fn = torch.nn.functional.mse_loss if loss == "mse" else torch.nn.functional.smooth_l1_loss
    fn(q, y, reduction="none").mean(dim=1).sum().backward()
    return torch.cat([p.grad.flatten() for p in leaves])


@pytest.mark.parametrize("algo, loss", [("dqn", "mse"), ("double", "mse"), ("dueling", "mse"), ("dueling", "huber")])
def test_hand_written_gradient_matches_autograd(algo, loss):
    dqn = DQN(algo, [0, 1, 2], 2, 4, hidden=(16, 8), gamma=0.9, loss=loss)
    obs, action, reward, next_obs, term = batch(3)
    obs_t, action_t = torch.from_numpy(obs), torch.from_numpy(action)
    with torch.no_grad():
        nq = dqn.q_network(torch.from_numpy(next_obs)) if algo == "double" else None
        y = td_target(torch.from_numpy(reward), torch.from_numpy(term), dqn.target_network(torch.from_numpy(next_obs)),
                      0.9, nq)
    expected = autograd_loss_grad(dqn.q_network, obs_t, action_t, y, loss)
    dqn.update(Batch(obs, action, reward, next_obs, term))
    torch.testing.assert_close(dqn.q_network.grad_flat[: expected.numel()], expected, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("algo", ["dqn", "double", "dueling"])
def test_updates_reuse_the_buffers_of_the_step_before(algo):
    """The hidden layers' outputs and gradients go into the same buffers at every step: fresh
    aligned blocks at every step, between a Box2D env's small allocations, fragmented glibc's heap
    without bound (the LunarLander study grew by tens of MB a minute). The Q-values a call returns
    are its own, and the same as without the buffers."""
    dqn = DQN(algo, [0, 1], 2, 4, hidden=(16, 8))
    data = Batch(*batch(2))
    obs = np.random.default_rng(1).random((2, 2), dtype=np.float32)

    def buffers():
        return {id(net): {k: t.data_ptr() for k, t in net.scratch._tensors.items()}
                for net in (dqn.q_network, dqn.target_network)}

    dqn.update(data)
    dqn.greedy_actions(obs)
    before, acts = buffers(), [a.data_ptr() for a in dqn.q_network.activations[1:]]
    for _ in range(3):
        dqn.update(data)
        dqn.greedy_actions(obs)
    assert buffers() == before and [a.data_ptr() for a in dqn.q_network.activations[1:]] == acts
    assert all(ptrs for ptrs in before.values())

    net, x = dqn.q_network, torch.from_numpy(batch(2)[0])
    q = net(x)
    kept = q.clone()
    net(x * 2.0)
    assert torch.equal(q, kept)
    assert torch.equal(q, mlp_forward(net.weights, net.biases, x, net.head_mask))


def test_scratch_keeps_at_most_its_limit():
    scratch = Scratch(limit=2)
    a = scratch("x", (2, 3))
    assert scratch("x", (2, 3)) is a and scratch("x", (3, 3)) is not a
    scratch("y", (1,))
    assert len(scratch) == 2 and scratch("x", (2, 3)) is not a  # the oldest was dropped
    with torch.inference_mode():
        b = scratch("z", (2,))
    b.add_(1.0)  # made under inference mode (evaluate.greedy_q), written outside it


def test_epsilon_schedule():
    assert linear_epsilon(0, 1.0, 0.05, 100) == 1.0
    assert linear_epsilon(50, 1.0, 0.05, 100) == pytest.approx(0.525)
    assert linear_epsilon(10_000, 1.0, 0.05, 100) == 0.05


def batch(n, b=8, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.random((n, b, 2), dtype=np.float32), rng.integers(0, 4, (n, b)),
            rng.random((n, b), dtype=np.float32), rng.random((n, b, 2), dtype=np.float32),
            (rng.random((n, b)) < 0.2).astype(np.float32))


@pytest.mark.parametrize("algo", ["dqn", "double", "dueling"])
def test_agents_in_a_batch_are_independent(algo):
    """Agent 0's update does not depend on agent 1's data, and equals the same agent trained alone."""
    data = batch(2)
    other = [a.copy() for a in data]
    other[2][1] += 100.0  # change agent 1's rewards only
    runs = []
    for d in (data, other):
        dqn = DQN(algo, [0, 1], 2, 4, hidden=(16,), lr=1e-2, max_grad_norm=1.0)
        dqn.update(Batch(*d))
        runs.append(dqn.q_network.agent_params(0))
    alone = DQN(algo, [0], 2, 4, hidden=(16,), lr=1e-2, max_grad_norm=1.0)
    alone.update(Batch(*[a[:1] for a in data]))
    for p0, p1, pa in zip(*runs, alone.q_network.agent_params(0)):
        assert torch.equal(p0, p1)
        assert torch.equal(p0, pa)


def test_agent_weights_come_from_its_seed():
    a, b = DQN("dqn", [3, 4], 2, 4), DQN("dqn", [4], 2, 4)
    wa, wb = a.q_network.weights[0], b.q_network.weights[0]
    assert torch.equal(wa[1], wb[0]) and not torch.equal(wa[0], wa[1])


def test_grad_clipping_is_per_agent():
    dqn = DQN("dqn", [0, 1], 2, 4, hidden=(16,), max_grad_norm=0.01)
    dqn.update(Batch(*batch(2)))
    net = dqn.q_network
    norms = torch.stack([g.pow(2).flatten(1).sum(1) for g in net.grad_weights + net.grad_biases]).sum(0).sqrt()
    assert torch.all(norms <= 0.01 + 1e-6)


def test_update_moves_toward_target_and_sync_copies():
    dqn = DQN("dqn", [0], 2, 4, hidden=(16,), lr=1e-2)
    data = batch(1)
    losses = [float(dqn.update(Batch(*data))[0]) for _ in range(50)]
    assert losses[-1] < losses[0]
    dqn.sync_target()
    obs = torch.from_numpy(data[0])
    assert torch.equal(dqn.q_network(obs), dqn.target_network(obs))


def test_bad_algo_and_loss():
    with pytest.raises(ValueError, match="algo must be one of"):
        DQN("ppo", [0], 2, 4)
    with pytest.raises(ValueError, match="loss must be"):
        DQN("dqn", [0], 2, 4, loss="l1")


def test_agent_random_streams_depend_only_on_seed():
    a, b = AgentRandom([5, 7]), AgentRandom([7])
    np.testing.assert_array_equal(a.uniform(12, AgentRandom.SAMPLE, 32)[1], b.uniform(12, AgentRandom.SAMPLE, 32)[0])
    u = AgentRandom([0]).uniform(0, AgentRandom.EXPLORE, 20_000)
    assert 0 <= u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.01
    assert not np.array_equal(a.uniform(1, 0, 4), a.uniform(2, 0, 4))


@pytest.mark.parametrize("loss", ["mse", "huber"])
def test_loss_is_the_loss_the_fast_update_reports(loss):
    """`DQN.loss` (what notebook 00 shows) works on any DQN and is the TD loss the fast update steps on."""
    dqn = DQN("double", [0, 1], 2, 4, hidden=(16,), loss=loss)
    data = Batch(*batch(2))
    value = dqn.loss(data)
    assert value.shape == (2,) and value.requires_grad
    np.testing.assert_array_equal(value.detach().numpy(), dqn.update(data))

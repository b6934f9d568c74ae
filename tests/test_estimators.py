import math
import re

import pytest
import torch
from torch import nn

from torchrl_pmic.estimators import (
    CLUB,
    MINE,
    CategoricalCLUB,
    dv_per_sample,
    jsd_per_sample,
    marginal_log_mean_exp,
    split_scores,
)


def softplus(x):
    return math.log1p(math.exp(x))


def leaky_relu(x):
    return x if x > 0 else 0.01 * x


def test_jsd_dv_per_sample_by_hand():
    table = [[0.5, -1.0, 2.0], [0.3, 1.5, -0.2], [-0.7, 0.1, 0.9]]
    scores = torch.tensor(table, dtype=torch.float64)
    n = len(table)
    marginal = [sum(softplus(table[i][j]) for j in range(n) if j != i) / (n - 1) for i in range(n)]
    jsd = [2 * math.log(2) - softplus(-table[i][i]) - marginal[i] for i in range(n)]
    off = [table[j][k] for j in range(n) for k in range(n) if j != k]
    lme = math.log(sum(math.exp(t) for t in off) / len(off))
    dv = [table[i][i] - lme for i in range(n)]
    torch.testing.assert_close(jsd_per_sample(*split_scores(scores)), torch.tensor(jsd, dtype=torch.float64))
    torch.testing.assert_close(dv_per_sample(*split_scores(scores)), torch.tensor(dv, dtype=torch.float64))
    torch.testing.assert_close(marginal_log_mean_exp(split_scores(scores)[1]), torch.tensor(lme, dtype=torch.float64))


def test_jsd_zero_critic_and_upper_bound():
    assert torch.equal(jsd_per_sample(*split_scores(torch.zeros(4, 4))), torch.zeros(4))
    # A perfect critic (large on the diagonal, very negative elsewhere) approaches 2 log 2.
    scores = torch.full((4, 4), -50.0).fill_diagonal_(50.0)
    torch.testing.assert_close(jsd_per_sample(*split_scores(scores)), torch.full((4,), 2 * math.log(2)))


def test_dv_is_stable_for_large_scores():
    scores = torch.full((3, 3), 1000.0)
    assert torch.equal(dv_per_sample(*split_scores(scores)), torch.zeros(3))


@pytest.mark.parametrize("fn", [jsd_per_sample, dv_per_sample])
def test_bound_functions_reject_bad_shapes(fn):
    with pytest.raises(ValueError, match=r"\[B\] and `marginal` \[B, M\]"):
        fn(torch.zeros(3), torch.zeros(2, 2))
    with pytest.raises(ValueError, match="at least one marginal sample"):
        fn(torch.zeros(1), torch.zeros(1, 0))
    with pytest.raises(ValueError, match="at least one marginal sample"):
        fn(torch.zeros(1), torch.zeros(1, 1), exclude_diagonal=True)
    with pytest.raises(ValueError, match="square"):
        fn(torch.zeros(3), torch.zeros(3, 2), exclude_diagonal=True)
    with pytest.raises(ValueError, match=r"square \[B, B\]"):
        split_scores(torch.zeros(3, 2))
    with pytest.raises(ValueError, match="at least 2 samples"):
        split_scores(torch.zeros(1, 1))


def test_split_scores_matches_a_mask():
    scores = torch.randn(7, 7)
    joint, marginal = split_scores(scores)
    assert torch.equal(joint, scores.diagonal())
    assert torch.equal(marginal, scores[~torch.eye(7, dtype=torch.bool)].view(7, 6))
    for fn in (jsd_per_sample, dv_per_sample):  # the square fast path gives the same values
        torch.testing.assert_close(fn(joint, scores, exclude_diagonal=True), fn(joint, marginal))


@pytest.mark.parametrize("bound", ["jsd", "dv"])
def test_mine_with_k_marginals_uses_groups_of_k_plus_one(bound):
    torch.manual_seed(0)
    full = MINE(5, 3, bound=bound)
    state, action = torch.randn(10, 5), torch.randn(10, 3)
    grouped = MINE(5, 3, bound=bound, marginals=3)
    grouped.load_state_dict(full.state_dict())
    scores = full.scores(state, action)
    joint, marginal = grouped.critic_terms(state, action)
    # groups {0..3}, {4..7}, {8, 9, 0, 1} (the last one wraps around)
    groups = [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 0, 1]]
    expected = torch.stack([scores[i, [j for j in g if j != i]] for g in groups for i in g][:10])
    torch.testing.assert_close(joint, scores.diagonal())
    torch.testing.assert_close(marginal, expected)
    per_sample = jsd_per_sample if bound == "jsd" else dv_per_sample
    torch.testing.assert_close(grouped(state, action), per_sample(joint, expected))
    # with K = B - 1 there is one group: every other sample, as marginals=None
    every = MINE(5, 3, bound=bound, marginals=9)
    every.load_state_dict(full.state_dict())
    torch.testing.assert_close(every(state, action), full(state, action))
    with pytest.raises(ValueError, match="marginals=3"):
        grouped(state[:3], action[:3])


def _set_weights(linear, weight, bias):
    with torch.no_grad():
        linear.weight.copy_(torch.tensor(weight, dtype=torch.float64))
        linear.bias.copy_(torch.tensor(bias, dtype=torch.float64))


def _encode_by_hand(x, w1, b1, w2, b2, activated=True):
    hidden = [leaky_relu(sum(w * xi for w, xi in zip(row, x)) + b) for row, b in zip(w1, b1)]
    out = [sum(w * h for w, h in zip(row, hidden)) + b for row, b in zip(w2, b2)]
    return [leaky_relu(o) for o in out] if activated else out


@pytest.mark.parametrize("activated", [True, False])
@pytest.mark.parametrize("bound", ["jsd", "dv"])
def test_mine_with_fixed_weights_by_hand(bound, activated):
    mine = MINE(2, 1, hidden_dim=2, embed_dim=2, bound=bound, activate_embeddings=activated).double()
    s_params = ([[1.0, -0.5], [0.3, 0.8]], [0.1, -0.2], [[0.7, -1.2], [0.4, 0.9]], [0.0, 0.3])
    u_params = ([[1.5], [-0.6]], [0.2, 0.1], [[-0.3, 0.5], [1.1, 0.2]], [0.05, -0.1])
    for (w1, b1, w2, b2), encoder in ((s_params, mine.state_encoder), (u_params, mine.action_encoder)):
        _set_weights(encoder[0], w1, b1)
        _set_weights(encoder[2], w2, b2)
    states = [[0.5, -1.0], [1.2, 0.3], [-0.4, 0.8]]
    actions = [[0.7], [-1.1], [0.2]]
    e_s = [_encode_by_hand(s, *s_params, activated=activated) for s in states]
    e_u = [_encode_by_hand(u, *u_params, activated=activated) for u in actions]
    assert activated or min(min(e) for e in e_s + e_u) < 0  # the weights reach the negative side
    table = [[sum(a * b for a, b in zip(e_s[i], e_u[j])) for j in range(3)] for i in range(3)]

    state = torch.tensor(states, dtype=torch.float64)
    action = torch.tensor(actions, dtype=torch.float64)
    scores = mine.scores(state, action)
    torch.testing.assert_close(scores, torch.tensor(table, dtype=torch.float64))
    expected = jsd_per_sample(*split_scores(scores)) if bound == "jsd" else dv_per_sample(*split_scores(scores))
    torch.testing.assert_close(mine(state, action), expected)


def test_mine_scores_are_pairwise_critic_values():
    torch.manual_seed(0)
    mine = MINE(3, 2)
    state, action = torch.randn(5, 3), torch.randn(5, 2)
    scores = mine.scores(state, action)
    for i in range(5):
        for j in range(5):
            critic = (mine.state_encoder(state[i]) * mine.action_encoder(action[j])).sum()
            torch.testing.assert_close(scores[i, j], critic)


def _naive_club(club, state, action):
    mean, log_var = club.gaussian_params(state)
    normal = torch.distributions.Normal(mean.unsqueeze(1), (0.5 * log_var).exp().unsqueeze(1))
    log_q = normal.log_prob(action.unsqueeze(0)).sum(-1)  # [i, j] = log q(u_j | s_i)
    n = state.shape[0]
    joint = log_q.diagonal()
    return joint - (log_q.sum(1) - joint) / (n - 1), joint


def test_club_closed_form_matches_naive():
    torch.manual_seed(0)
    club = CLUB(4, 3).double()
    state = torch.randn(7, 4, dtype=torch.float64)
    action = 3.0 + 2.0 * torch.randn(7, 3, dtype=torch.float64)
    expected, joint = _naive_club(club, state, action)
    torch.testing.assert_close(club(state, action), expected)
    torch.testing.assert_close(club.log_likelihood(state, action), joint)


def test_club_bound_parts_are_the_state_charge_and_the_action_payment_of_its_value():
    torch.manual_seed(0)
    club = CLUB(4, 3).double()
    state = torch.randn(7, 4, dtype=torch.float64)
    action = 3.0 + 2.0 * torch.randn(7, 3, dtype=torch.float64)
    charge, payment = club.bound_parts(state, action)
    torch.testing.assert_close(charge - payment, club(state, action))
    # by their definitions, from the Gaussian's parameters directly
    mean, log_var = club.gaussian_params(state)
    squared = (action.unsqueeze(0) - mean.unsqueeze(1)).pow(2) / log_var.exp().unsqueeze(1)  # [i, j, d]
    torch.testing.assert_close(charge, 0.5 * squared.sum((1, 2)) / 6)
    torch.testing.assert_close(payment, 0.5 * squared.diagonal().sum(0) * 7 / 6)
    # a sample's payment depends on its own action alone: moving one action changes that payment only
    moved = action.clone()
    moved[0] += 1.0
    _, other_payment = club.bound_parts(state, moved)
    assert not torch.allclose(other_payment[0], payment[0]) and torch.allclose(other_payment[1:], payment[1:])


def _near_deterministic_actions(n, generator):
    """s ~ N(0, I_8); u = tanh(s[:6] + 0.01 noise), in [-1, 1]^6."""
    state = torch.randn(n, 8, generator=generator)
    return state, torch.tanh(state[:, :6] + 0.01 * torch.randn(n, 6, generator=generator))


def _trained_club(log_var_bound):
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    club = CLUB(8, 6, log_var_bound=log_var_bound) if log_var_bound else CLUB(8, 6)
    optim = torch.optim.Adam(club.parameters(), lr=1e-3)
    for _ in range(500):
        loss = -club.log_likelihood(*_near_deterministic_actions(256, generator)).mean()
        optim.zero_grad()
        loss.backward()
        optim.step()
    return club


def test_club_default_log_var_floor_caps_the_bound_on_near_deterministic_actions():
    """With the authors' range the variance stays >= e^-1, so at a good fit the mean bound is at
    most e * sum_d Var(u_d); the old range (5) lets it grow e^4 times past that."""
    state, action = _near_deterministic_actions(1024, torch.Generator().manual_seed(1))
    cap = math.e * action.var(0).sum().item()
    club = _trained_club(None)
    with torch.no_grad():
        _, log_var = club.gaussian_params(state)
        value = club(state, action).mean().item()
    assert club.log_var_bound == 1.0
    assert log_var.min() >= -1.0 and log_var.mean() < -0.9  # the fit pushes it to its floor
    assert 0.5 * cap < value <= 1.03 * cap
    wide_club = _trained_club(5.0)
    with torch.no_grad():
        wide = wide_club(state, action).mean().item()
    assert wide > 10 * cap


def test_mine_activated_embeddings_stay_less_negative_far_from_the_data():
    """Trained alike on the same data, MINE with the authors' post-activation embeddings gives
    markedly less negative per-sample values than the linear-output encoder on inputs x5."""

    def batch(n, generator):
        state = torch.randn(n, 8, generator=generator)
        noise = 0.1 * torch.randn(n, 3, generator=generator)
        return state, torch.tanh(0.5 * state[:, :4] @ torch.ones(4, 3) + noise)

    probe_state, probe_action = batch(512, torch.Generator().manual_seed(99))
    for seed in range(3):
        far = {}
        for activated in (True, False):
            torch.manual_seed(seed)
            generator = torch.Generator().manual_seed(seed)
            mine = MINE(8, 3, activate_embeddings=activated)
            optim = torch.optim.Adam(mine.parameters(), lr=1e-3)
            for _ in range(300):
                loss = -mine(*batch(256, generator)).mean()
                optim.zero_grad()
                loss.backward()
                optim.step()
            with torch.no_grad():
                assert mine(probe_state, probe_action).mean() > 0.5  # both fit the data
                far[activated] = mine(5 * probe_state, 5 * probe_action).mean().item()
        assert far[False] < far[True] < 0 and far[True] > 0.5 * far[False], far


def test_club_log_var_is_bounded():
    club = CLUB(2, 2, log_var_bound=3.0)
    with torch.no_grad():
        club.log_var_net[2].bias.fill_(1e3)
    _, log_var = club.gaussian_params(torch.randn(5, 2))
    assert log_var.max() <= 3.0
    torch.testing.assert_close(log_var, torch.full_like(log_var, 3.0))


def _naive_categorical_club(club, state, index):
    logits = club.logits_net(state).split(club.action_sizes, dim=-1)
    n = state.shape[0]

    def log_q(i, j):  # log q(u_j | s_i), one categorical per agent
        return sum(
            torch.distributions.Categorical(logits=chunk[i]).log_prob(index[j, agent])
            for agent, chunk in enumerate(logits)
        )

    joint = torch.stack([log_q(i, i) for i in range(n)])
    others = torch.stack([sum(log_q(i, j) for j in range(n) if j != i) / (n - 1) for i in range(n)])
    return joint - others, joint


def test_categorical_club_matches_naive_for_indices_and_one_hot():
    torch.manual_seed(0)
    club = CategoricalCLUB(4, [3, 2, 4]).double()
    state = torch.randn(6, 4, dtype=torch.float64)
    index = torch.stack([torch.randint(size, (6,)) for size in (3, 2, 4)], dim=-1)
    one_hot = torch.cat([nn.functional.one_hot(index[:, a], size) for a, size in enumerate((3, 2, 4))], dim=-1)
    expected, joint = _naive_categorical_club(club, state, index)
    for action in (index, one_hot, one_hot.double(), one_hot.bool()):
        torch.testing.assert_close(club(state, action), expected)
        torch.testing.assert_close(club.log_likelihood(state, action), joint)


def test_categorical_club_constructor_forms():
    assert CategoricalCLUB(4, 5, n_agents=3).action_sizes == (5, 5, 5)
    assert CategoricalCLUB(4, [5, 5, 5], n_agents=3).n_agents == 3
    with pytest.raises(ValueError, match="n_agents"):
        CategoricalCLUB(4, 5)
    with pytest.raises(ValueError, match="n_agents"):
        CategoricalCLUB(4, [5, 5], n_agents=3)
    with pytest.raises(TypeError, match="action_sizes"):
        CategoricalCLUB(4, [5.0, 5])


def test_categorical_club_rejects_bad_actions():
    club = CategoricalCLUB(4, [3, 3])
    state = torch.randn(5, 4)
    with pytest.raises(ValueError, match=re.escape("integer indices of shape [*batch, 2]")):
        club(state, torch.zeros(5, 2))  # float indices
    with pytest.raises(ValueError, match=re.escape("got shape (5, 5)")):
        club(state, torch.zeros(5, 5))
    with pytest.raises(ValueError, match=r"\[0, size\)"):
        club(state, torch.tensor([[0, 3]] * 5))
    with pytest.raises(ValueError, match="same leading"):
        club(state, torch.zeros(4, 2, dtype=torch.long))


def _estimators():
    return [MINE(3, 2, bound="jsd"), MINE(3, 2, bound="dv"), CLUB(3, 2), CategoricalCLUB(3, [4, 4])]


def _action(estimator, shape):
    if isinstance(estimator, CategoricalCLUB):
        return torch.randint(4, (*shape, 2))
    return torch.randn(*shape, 2)


@pytest.mark.parametrize("index", range(4))
def test_leading_batch_shapes(index):
    torch.manual_seed(0)
    estimator = _estimators()[index]
    state, action = torch.randn(4, 5, 3), _action(estimator, (4, 5))
    out = estimator(state, action)
    assert out.shape == (4, 5)
    flat_action = action.reshape(20, -1)
    torch.testing.assert_close(out, estimator(state.reshape(20, 3), flat_action).reshape(4, 5))
    if not isinstance(estimator, MINE):
        assert estimator.log_likelihood(state, action).shape == (4, 5)


@pytest.mark.parametrize("index", range(4))
def test_single_sample_raises(index):
    estimator = _estimators()[index]
    name = type(estimator).__name__
    for shape in ((1,), ()):
        with pytest.raises(ValueError, match=f"{name} needs at least 2 samples.*got 1"):
            estimator(torch.randn(*shape, 3), _action(estimator, shape))
    if not isinstance(estimator, MINE):
        assert estimator.log_likelihood(torch.randn(1, 3), _action(estimator, (1,))).shape == (1,)


@pytest.mark.parametrize("index", range(4))
def test_wrong_last_dim_names_argument(index):
    estimator = _estimators()[index]
    with pytest.raises(ValueError, match=re.escape("`state` must have shape [*batch, 3], got (8, 4)")):
        estimator(torch.randn(8, 4), _action(estimator, (8,)))
    if isinstance(estimator, CategoricalCLUB):
        return
    with pytest.raises(ValueError, match=re.escape("`action` must have shape [*batch, 2], got (8, 3)")):
        estimator(torch.randn(8, 3), torch.randn(8, 3))


@pytest.mark.parametrize("index", range(3))
def test_mismatched_inputs_raise(index):
    estimator = _estimators()[index]
    with pytest.raises(ValueError, match=re.escape("same leading (batch) shape, got (8, 3) and (7, 2)")):
        estimator(torch.randn(8, 3), torch.randn(7, 2))
    with pytest.raises(TypeError, match="`state` must be a floating point tensor"):
        estimator(torch.zeros(8, 3, dtype=torch.long), torch.randn(8, 2))


def test_constructor_validation():
    with pytest.raises(ValueError, match="`bound` must be one of"):
        MINE(3, 2, bound="nwj")
    with pytest.raises(ValueError, match="state_dim"):
        MINE(0, 2)
    with pytest.raises(ValueError, match="log_var_bound"):
        CLUB(3, 2, log_var_bound=0.0)


def test_architecture():
    mine = MINE(5, 3, hidden_dim=16, embed_dim=8)
    for encoder, in_dim in ((mine.state_encoder, 5), (mine.action_encoder, 3)):
        first, act, last, out_act = encoder  # the authors' post-activation embeddings
        assert (first.in_features, first.out_features, last.out_features) == (in_dim, 16, 8)
        assert isinstance(act, nn.LeakyReLU) and isinstance(out_act, nn.LeakyReLU)
    linear = MINE(5, 3, activate_embeddings=False)
    assert [type(layer) for layer in linear.state_encoder] == [nn.Linear, nn.LeakyReLU, nn.Linear]
    club = CLUB(5, 3)
    assert club.mean_net[0].out_features == club.log_var_net[0].out_features == 32
    assert CategoricalCLUB(5, [2, 3]).logits_net[-1].out_features == 5
    assert set(CategoricalCLUB(5, [2, 3]).state_dict()) == {
        "logits_net.0.weight",
        "logits_net.0.bias",
        "logits_net.2.weight",
        "logits_net.2.bias",
    }


@pytest.mark.parametrize("make", [lambda: CLUB(6, 4), lambda: CategoricalCLUB(6, [2, 2])])
def test_likelihood_and_bound_match_the_separate_calls(make):
    torch.manual_seed(0)
    club = make()
    state = torch.randn(16, 6)
    action = torch.randn(16, 4) if isinstance(club, CLUB) else torch.randint(2, (16, 2))
    likelihood, bound = club.likelihood_and_bound(state, action)
    torch.testing.assert_close(likelihood, club.log_likelihood(state, action))
    torch.testing.assert_close(bound, club(state, action))
    assert likelihood.requires_grad and not bound.requires_grad


def _noisy_table_samples(n: int, eps: float, generator: torch.Generator):
    """s uniform over 4 one-hot states; agent a plays bit a of s, flipped with probability eps."""
    s = torch.randint(4, (n,), generator=generator)
    bits = torch.stack([s // 2, s % 2], dim=-1)
    flips = torch.rand(n, 2, generator=generator) < eps
    return nn.functional.one_hot(s, 4).float(), torch.where(flips, 1 - bits, bits)


def test_categorical_club_on_a_table_with_known_mutual_information():
    """I(s;u) = H(u) - H(u|s) = log 4 - 2 h(eps); CLUB at the true q(u|s) has the closed form
    -2 h(eps) - log(1 - eps) - log(eps) (u' drawn from the uniform marginal), an upper bound."""
    eps = 0.1
    h = -(eps * math.log(eps) + (1 - eps) * math.log(1 - eps))
    true_mi = math.log(4) - 2 * h
    club_at_truth = -2 * h - math.log(1 - eps) - math.log(eps)
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    club = CategoricalCLUB(4, [2, 2], hidden_dim=16)
    optim = torch.optim.Adam(club.parameters(), lr=1e-2)
    for _ in range(300):
        state, action = _noisy_table_samples(512, eps, generator)
        (-club.log_likelihood(state, action).mean()).backward()
        optim.step()
        optim.zero_grad()
    state, action = _noisy_table_samples(8192, eps, generator)
    with torch.no_grad():
        estimate = club(state, action).mean().item()
        nll = -club.log_likelihood(state, action).mean().item()
    assert nll == pytest.approx(2 * h, abs=0.02)  # q(u|s) learned the table
    assert estimate == pytest.approx(club_at_truth, abs=0.05)
    assert estimate > true_mi + 0.5  # an upper bound, and here a loose one


def test_categorical_club_of_a_deterministic_action_exceeds_its_entropy():
    """u = f(s) bijective: I(s;u) = H(u) = log 4, and CLUB's upper bound grows past it as q sharpens."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(1)
    club = CategoricalCLUB(4, [2, 2], hidden_dim=16)
    optim = torch.optim.Adam(club.parameters(), lr=1e-2)
    for _ in range(300):
        state, action = _noisy_table_samples(512, 0.0, generator)
        (-club.log_likelihood(state, action).mean()).backward()
        optim.step()
        optim.zero_grad()
    state, action = _noisy_table_samples(4096, 0.0, generator)
    with torch.no_grad():
        assert club(state, action).mean().item() > math.log(4)
        assert -club.log_likelihood(state, action).mean().item() < 0.05  # H(u|s) = 0

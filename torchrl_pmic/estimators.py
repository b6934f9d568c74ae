"""Neural mutual-information estimators used by PMIC's Du-MIE.

:class:`MINE` gives a lower bound of :math:`I(s; u)` (trained on the positive
buffer), :class:`CLUB` and :class:`CategoricalCLUB` give an upper bound
(trained on the negative buffer). All of them take a batch of joint samples
``(s_i, u_i)`` and use every other sample of the same batch as a
product-of-marginals sample ``(s_i, u_j), j != i``: nothing is shuffled, so a
given batch always gives the same estimate.

The bounds of :class:`MINE` are also available as pure functions of a score
matrix (:func:`jsd_per_sample`, :func:`dv_per_sample`,
:func:`marginal_log_mean_exp`), which the losses in :mod:`torchrl_pmic.objectives`
reuse.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from torchrl_pmic.all_pairs import jsd_all_pairs

__all__ = [
    "MINE",
    "CLUB",
    "CategoricalCLUB",
    "split_scores",
    "jsd_per_sample",
    "dv_per_sample",
    "marginal_log_mean_exp",
]

_LOG2 = math.log(2.0)


def _mlp(
    in_dim: int, hidden_dim: int, out_dim: int, activation: type[nn.Module], *, activate_output: bool = False
) -> nn.Sequential:
    layers = [nn.Linear(in_dim, hidden_dim), activation(), nn.Linear(hidden_dim, out_dim)]
    if activate_output:
        layers.append(activation())
    return nn.Sequential(*layers)


def _check_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"`{name}` must be an int, got {type(value).__name__}.")
    if value < 1:
        raise ValueError(f"`{name}` must be positive, got {value}.")
    return value


def _check_input(name: str, tensor, dim: int) -> None:
    if not isinstance(tensor, Tensor):
        raise TypeError(f"`{name}` must be a torch.Tensor, got {type(tensor).__name__}.")
    if not tensor.is_floating_point():
        raise TypeError(f"`{name}` must be a floating point tensor, got dtype {tensor.dtype}.")
    if tensor.ndim == 0 or tensor.shape[-1] != dim:
        raise ValueError(f"`{name}` must have shape [*batch, {dim}], got {tuple(tensor.shape)}.")


def _leading_shape(owner: str, state: Tensor, action: Tensor, min_samples: int) -> torch.Size:
    """Returns the common leading (batch) shape of ``state`` and ``action``."""
    leading = state.shape[:-1]
    if action.shape[:-1] != leading:
        raise ValueError(
            f"`state` and `action` must have the same leading (batch) shape, "
            f"got {tuple(state.shape)} and {tuple(action.shape)}."
        )
    if leading.numel() < min_samples:
        raise ValueError(
            f"{owner} needs at least {min_samples} samples in the batch (the other samples "
            f"of the batch are its marginal samples), got {leading.numel()} "
            f"(state shape {tuple(state.shape)})."
        )
    return leading


def _check_terms(joint: Tensor, marginal: Tensor, exclude_diagonal: bool) -> None:
    if joint.ndim != 1 or marginal.ndim != 2 or marginal.shape[0] != joint.shape[0]:
        raise ValueError(
            f"`joint` must be [B] and `marginal` [B, M], got {tuple(joint.shape)} and {tuple(marginal.shape)}."
        )
    if exclude_diagonal and marginal.shape[1] != marginal.shape[0]:
        raise ValueError(
            f"With exclude_diagonal=True `marginal` must be the square [B, B] critic matrix, "
            f"got {tuple(marginal.shape)}."
        )
    if marginal.shape[1] - int(exclude_diagonal) < 1:
        raise ValueError("`marginal` needs at least one marginal sample per row (B >= 2).")


def split_scores(scores: Tensor) -> tuple[Tensor, Tensor]:
    """Splits a ``[B, B]`` critic matrix into its joint and marginal terms.

    Returns ``(joint, marginal)``: the diagonal ``T_ii`` (``[B]``) and, per row,
    the off-diagonal entries ``T_ij, j != i`` (``[B, B - 1]``).

    Examples:
        >>> import torch
        >>> joint, marginal = split_scores(torch.arange(9.0).view(3, 3))
        >>> joint, marginal
        (tensor([0., 4., 8.]), tensor([[1., 2.],
                [3., 5.],
                [6., 7.]]))
    """
    if not isinstance(scores, Tensor) or scores.ndim != 2 or scores.shape[0] != scores.shape[1]:
        shape = tuple(scores.shape) if isinstance(scores, Tensor) else type(scores).__name__
        raise ValueError(f"`scores` must be a square [B, B] tensor, got {shape}.")
    batch = scores.shape[0]
    if batch < 2:
        raise ValueError(f"`scores` needs at least 2 samples (B >= 2), got B={batch}.")
    # Dropping the first entry makes each diagonal element the last of a row of B + 1.
    off = scores.flatten()[1:].view(batch - 1, batch + 1)[:, :-1].reshape(batch, batch - 1)
    return scores.diagonal(), off


def jsd_per_sample(joint: Tensor, marginal: Tensor, *, exclude_diagonal: bool = False) -> Tensor:
    """Per-sample Jensen-Shannon MI lower bound (PMIC Eq. (7), shifted by ``2 log 2``).

    ``v_i = 2 log 2 - softplus(-T_ii) - mean_j softplus(T_ij)`` over the marginal
    samples ``j`` of row ``i``: a zero critic gives 0 and the bound never exceeds
    ``2 log 2``.

    Args:
        joint (Tensor): ``[B]`` critic values on the joint samples, ``T(s_i, u_i)``.
        marginal (Tensor): ``[B, M]`` critic values on marginal samples, ``T(s_i, u_j)``.

    Keyword Args:
        exclude_diagonal (bool): ``marginal`` is the square ``[B, B]`` critic matrix
            and its diagonal (the joint samples) is left out: every other sample
            is a marginal sample, with no ``[B, B - 1]`` copy. Defaults to ``False``.

    Returns:
        a ``[B]`` tensor whose mean is the bound.

    Examples:
        >>> import torch
        >>> jsd_per_sample(torch.zeros(3), torch.zeros(3, 3), exclude_diagonal=True)
        tensor([0., 0., 0.])
    """
    _check_terms(joint, marginal, exclude_diagonal)
    softplus = F.softplus(marginal)
    if exclude_diagonal:
        marginal_term = (softplus.sum(-1) - softplus.diagonal()) / (marginal.shape[1] - 1)
    else:
        marginal_term = softplus.mean(-1)
    return 2 * _LOG2 - F.softplus(-joint) - marginal_term


def marginal_log_mean_exp(marginal: Tensor, *, exclude_diagonal: bool = False) -> Tensor:
    """``log mean exp(T_ij)`` over every marginal entry, computed stably.

    Args:
        marginal (Tensor): ``[B, M]`` critic values on marginal samples.

    Keyword Args:
        exclude_diagonal (bool): ``marginal`` is the square ``[B, B]`` critic matrix
            whose diagonal is left out. Defaults to ``False``.

    Returns:
        a scalar tensor.

    Examples:
        >>> import torch
        >>> marginal_log_mean_exp(torch.zeros(4, 3))
        tensor(0.)
    """
    count = marginal.numel()
    if exclude_diagonal:
        eye = torch.eye(marginal.shape[0], dtype=torch.bool, device=marginal.device)
        marginal = marginal.masked_fill(eye, float("-inf"))
        count -= marginal.shape[0]
    return marginal.logsumexp(dim=(0, 1)) - math.log(count)


def dv_per_sample(joint: Tensor, marginal: Tensor, *, exclude_diagonal: bool = False) -> Tensor:
    """Per-sample Donsker-Varadhan MI lower bound (Belghazi et al., 2018).

    ``v_i = T_ii - log mean exp(T_jk)`` over all marginal entries: the log-mean-exp
    is one batch-global term, so the mean of ``v`` is exactly the DV bound.

    Args:
        joint (Tensor): ``[B]`` critic values on the joint samples.
        marginal (Tensor): ``[B, M]`` critic values on marginal samples.

    Keyword Args:
        exclude_diagonal (bool): as in :func:`jsd_per_sample`. Defaults to ``False``.

    Returns:
        a ``[B]`` tensor whose mean is the bound.

    Examples:
        >>> import torch
        >>> dv_per_sample(*split_scores(torch.eye(2)))
        tensor([1., 1.])
    """
    _check_terms(joint, marginal, exclude_diagonal)
    return joint - marginal_log_mean_exp(marginal, exclude_diagonal=exclude_diagonal)


class MINE(nn.Module):
    """MINE lower bound of :math:`I(s; u)` with a separable critic.

    The critic is ``T(s, u) = <E_s(s), E_u(u)>`` where each encoder is two fully
    connected layers with Leaky ReLUs (PMIC, appendix "Process of training MINE
    and CLUB"). By default the activation also ends each encoder, as in the
    authors' code: post-activation embeddings keep ``T`` from going far negative
    on inputs the critic never saw. On a batch, ``(s_i, u_i)`` are the joint
    samples and ``(s_i, u_j), j != i`` the product-of-marginals samples.

    Args:
        state_dim (int): size of the (joint) state ``s``.
        action_dim (int): size of the (joint) action ``u``.

    Keyword Args:
        hidden_dim (int, optional): hidden width of each encoder. Defaults to ``64``.
        embed_dim (int, optional): size of the embeddings whose inner product is
            the critic. Defaults to ``64``.
        bound (str, optional): ``"jsd"`` (PMIC Eq. (7), see :func:`~torchrl_pmic.estimators.jsd_per_sample`)
            or ``"dv"`` (Donsker-Varadhan, see :func:`~torchrl_pmic.estimators.dv_per_sample`).
            Defaults to ``"jsd"``.
        activation (type, optional): activation class used inside the encoders.
            Defaults to :class:`torch.nn.LeakyReLU`.
        activate_embeddings (bool, optional): apply ``activation`` to the
            encoders' outputs too (the authors' code). ``False`` ends each encoder
            in a linear layer, whose embeddings, and so ``T``, are unbounded in
            both directions. Defaults to ``True``.
        marginals (int, optional): how many marginal samples each joint sample is
            compared with. ``None`` (default, the authors' choice): every other
            sample of the batch, ``O(B^2)``. An int ``K``: the batch is cut into
            consecutive groups of ``K + 1`` samples (the last group wraps around to
            the batch's start) and each sample's marginal samples are the ``K``
            others of its group, ``O(B K)``: still deterministic, much cheaper for
            large batches, with a noisier marginal term. ``K`` must be below the
            batch size at call time.
        implementation (str, optional): how the all-pairs Jensen-Shannon bound is computed
            (``bound="jsd"``, ``marginals=None``; elsewhere it changes nothing). Every choice
            computes the same bound, values and gradients equal up to floating-point
            reassociation; they differ in speed only (:mod:`torchrl_pmic.all_pairs`):

            - ``"fused"`` (default): :func:`~torchrl_pmic.all_pairs.jsd_all_pairs`, one
              autograd node instead of a graph over the ``[B, B]`` critic matrix, its row
              sums of ``softplus(T)`` taken as ``relu(T) - log sigmoid(|T|)`` with one
              logarithm per 64 entries (``row_sums="sigmoid_products"``);
            - ``"fused_softplus"``: the same node with torch's softplus for the row sums
              (``row_sums="softplus"``);
            - ``"tensor"``: plain tensor operations on :meth:`critic_terms`.

    Inputs are ``state`` of shape ``[*batch, state_dim]`` and ``action`` of shape
    ``[*batch, action_dim]``; the batch must hold at least 2 samples. The forward
    returns a ``[*batch]`` per-sample estimate whose mean is the bound.

    Examples:
        >>> import torch
        >>> _ = torch.manual_seed(0)
        >>> mine = MINE(state_dim=6, action_dim=2, bound="dv")
        >>> state, action = torch.randn(32, 6), torch.randn(32, 2)
        >>> mine.scores(state, action).shape
        torch.Size([32, 32])
        >>> mine(state, action).shape
        torch.Size([32])
        >>> mine(state.reshape(4, 8, 6), action.reshape(4, 8, 2)).shape
        torch.Size([4, 8])
    """

    bounds = ("jsd", "dv")
    #: the ways to compute the all-pairs Jensen-Shannon bound, and the row sums each fused one takes
    implementations = ("fused", "fused_softplus", "tensor")
    _ROW_SUMS = {"fused": "sigmoid_products", "fused_softplus": "softplus"}

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        *,
        hidden_dim: int = 64,
        embed_dim: int = 64,
        bound: str = "jsd",
        activation: type[nn.Module] = nn.LeakyReLU,
        activate_embeddings: bool = True,
        marginals: int | None = None,
        implementation: str = "fused",
    ):
        super().__init__()
        if bound not in self.bounds:
            raise ValueError(f"`bound` must be one of {self.bounds}, got {bound!r}.")
        self.marginals = None if marginals is None else _check_positive_int("marginals", marginals)
        self.state_dim = _check_positive_int("state_dim", state_dim)
        self.action_dim = _check_positive_int("action_dim", action_dim)
        _check_positive_int("hidden_dim", hidden_dim)
        _check_positive_int("embed_dim", embed_dim)
        self.bound = bound
        if implementation not in self.implementations:
            raise ValueError(f"`implementation` must be one of {self.implementations}, got {implementation!r}.")
        self.implementation = implementation
        self.activate_embeddings = bool(activate_embeddings)
        activate = self.activate_embeddings
        self.state_encoder = _mlp(state_dim, hidden_dim, embed_dim, activation, activate_output=activate)
        self.action_encoder = _mlp(action_dim, hidden_dim, embed_dim, activation, activate_output=activate)

    def _embed(self, state: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        _check_input("state", state, self.state_dim)
        _check_input("action", action, self.action_dim)
        _leading_shape(type(self).__name__, state, action, min_samples=2)
        return (
            self.state_encoder(state.reshape(-1, self.state_dim)),
            self.action_encoder(action.reshape(-1, self.action_dim)),
        )

    def scores(self, state: Tensor, action: Tensor) -> Tensor:
        """Critic matrix ``scores[i, j] = T(s_i, u_j)`` of shape ``[B, B]``.

        ``B`` is the number of samples, all leading dimensions flattened.
        """
        state_embed, action_embed = self._embed(state, action)
        return state_embed @ action_embed.T

    def critic_terms(self, state: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        """The critic on the joint samples (``[B]``) and on the marginal samples.

        With ``marginals=None`` the second term is the whole ``[B, B]`` critic
        matrix, whose diagonal holds the joint samples (pass
        ``exclude_diagonal=True`` to the bound functions, as :meth:`per_sample`
        does); with ``marginals=K`` it is ``[B, K]``.
        """
        if self.marginals is None:
            scores = self.scores(state, action)
            return scores.diagonal(), scores
        state_embed, action_embed = self._embed(state, action)
        batch, group = state_embed.shape[0], self.marginals + 1
        if group > batch:
            raise ValueError(
                f"MINE(marginals={self.marginals}) needs a batch of more than {self.marginals} samples, got {batch}."
            )
        # Groups of K + 1 consecutive samples; the last one wraps around to the start.
        n_groups = -(-batch // group)
        index = torch.arange(n_groups * group, device=state_embed.device) % batch
        embed_dim = state_embed.shape[-1]
        blocks = torch.bmm(
            state_embed[index].view(n_groups, group, embed_dim),
            action_embed[index].view(n_groups, group, embed_dim).transpose(1, 2),
        )
        joint = blocks.diagonal(dim1=1, dim2=2).reshape(-1)[:batch]
        # the off-diagonal entries of each block: the same trick as split_scores
        off = blocks.reshape(n_groups, group * group)[:, 1:]
        off = off.reshape(n_groups, group - 1, group + 1)[:, :, :-1]
        return joint, off.reshape(n_groups * group, group - 1)[:batch]

    def per_sample(self, joint: Tensor, marginal: Tensor) -> Tensor:
        """Applies this estimator's bound to its :meth:`critic_terms`; returns ``[B]``."""
        bound = dv_per_sample if self.bound == "dv" else jsd_per_sample
        return bound(joint, marginal, exclude_diagonal=self.marginals is None)

    def marginal_log_mean_exp(self, marginal: Tensor) -> Tensor:
        """The DV marginal term ``log mean exp(T)`` of :meth:`critic_terms`' marginal part."""
        return marginal_log_mean_exp(marginal, exclude_diagonal=self.marginals is None)

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        if self.implementation != "tensor" and self.bound == "jsd" and self.marginals is None:
            row_sums = self._ROW_SUMS[self.implementation]
            return jsd_all_pairs(*self._embed(state, action), row_sums=row_sums).reshape(state.shape[:-1])
        return self.per_sample(*self.critic_terms(state, action)).reshape(state.shape[:-1])


class CLUB(nn.Module):
    """CLUB upper bound of :math:`I(s; u)` for continuous actions (Cheng et al., 2020).

    A diagonal Gaussian ``q(u | s) = N(mu(s), exp(logvar(s)))`` approximates the
    conditional distribution. It is trained by maximum likelihood
    (:meth:`log_likelihood`), and the forward returns the per-sample estimate
    ``v_i = log q(u_i | s_i) - mean_{j != i} log q(u_j | s_i)``, computed in
    closed form in ``O(B * action_dim)``.

    Args:
        state_dim (int): size of the (joint) state ``s``.
        action_dim (int): size of the (joint) action ``u``.

    Keyword Args:
        hidden_dim (int, optional): hidden width of the mean and log-variance
            heads. Defaults to ``32``.
        log_var_bound (float, optional): the log-variance is squashed into
            ``(-log_var_bound, log_var_bound)`` by a scaled tanh. Defaults to ``1.0``,
            the authors' plain ``tanh``: the variance never falls below ``e^-1``,
            which caps the per-sample value (it scales as ``1 / variance``) at a
            few nats for actions in ``[-1, 1]``. A wider range lets the variance
            follow annealed exploration noise down and the bound grow without limit.
        activation (type, optional): activation class used inside the heads.
            Defaults to :class:`torch.nn.LeakyReLU`.

    Examples:
        >>> import torch
        >>> _ = torch.manual_seed(0)
        >>> club = CLUB(state_dim=6, action_dim=2)
        >>> state, action = torch.randn(32, 6), torch.randn(32, 2)
        >>> club.log_likelihood(state, action).shape
        torch.Size([32])
        >>> club(state, action).shape
        torch.Size([32])
        >>> mean, log_var = club.gaussian_params(state)
        >>> bool(log_var.abs().max() < 1.0)
        True
    """

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        *,
        hidden_dim: int = 32,
        log_var_bound: float = 1.0,
        activation: type[nn.Module] = nn.LeakyReLU,
    ):
        super().__init__()
        self.state_dim = _check_positive_int("state_dim", state_dim)
        self.action_dim = _check_positive_int("action_dim", action_dim)
        _check_positive_int("hidden_dim", hidden_dim)
        if not log_var_bound > 0:
            raise ValueError(f"`log_var_bound` must be positive, got {log_var_bound}.")
        self.log_var_bound = float(log_var_bound)
        self.mean_net = _mlp(state_dim, hidden_dim, action_dim, activation)
        self.log_var_net = _mlp(state_dim, hidden_dim, action_dim, activation)

    def gaussian_params(self, state: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and bounded log-variance of ``q(u | s)``, each ``[*batch, action_dim]``."""
        _check_input("state", state, self.state_dim)
        return self._gaussian_params(state)

    def _gaussian_params(self, state: Tensor) -> tuple[Tensor, Tensor]:
        """:meth:`gaussian_params` of a state already checked."""
        bound = self.log_var_bound
        return self.mean_net(state), bound * torch.tanh(self.log_var_net(state) / bound)

    def _checked(self, state: Tensor, action: Tensor, min_samples: int):
        _check_input("state", state, self.state_dim)
        _check_input("action", action, self.action_dim)
        return _leading_shape(type(self).__name__, state, action, min_samples)

    def log_likelihood(self, state: Tensor, action: Tensor) -> Tensor:
        """Gaussian log-density ``log q(u_i | s_i)`` summed over action dims; shape ``[*batch]``."""
        self._checked(state, action, min_samples=0)
        return self._log_likelihood(action, *self.gaussian_params(state))

    @staticmethod
    def _log_likelihood(action: Tensor, mean: Tensor, log_var: Tensor) -> Tensor:
        squared = (action - mean).pow(2) * torch.exp(-log_var)
        return -0.5 * (squared + log_var + math.log(2 * math.pi)).sum(-1)

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        leading = self._checked(state, action, min_samples=2)
        mean, log_var = self._gaussian_params(state.reshape(-1, self.state_dim))
        return self._bound(action.reshape(-1, self.action_dim), mean, log_var).reshape(leading)

    def likelihood_and_bound(
        self, state: Tensor, action: Tensor, *, return_log_var: bool = False
    ) -> tuple[Tensor, ...]:
        """``(log_likelihood(s, u), forward(s, u).detach())`` from one pass of the heads.

        What :class:`~torchrl_pmic.objectives.CLUBLoss` needs: the likelihood to train
        on and the bound to log. With ``return_log_var=True`` a third entry holds the
        detached log-variance, ``[*batch, action_dim]`` (a diagnostic: the bound
        grows as it falls).
        """
        leading = self._checked(state, action, min_samples=2)
        action = action.reshape(-1, self.action_dim)
        mean, log_var = self._gaussian_params(state.reshape(-1, self.state_dim))
        joint, inv_var = (action - mean).pow(2), torch.exp(-log_var)
        likelihood = -0.5 * (joint * inv_var + log_var + math.log(2 * math.pi)).sum(-1)
        # the bound reuses the likelihood's (u_i - mu_i)^2 and exp(-log_var), outside the graph: the
        # same values as computing them again from the detached mean and log-variance, with fewer ops
        with torch.no_grad():
            bound = self._bound_of(action, mean, joint, inv_var)
        out: tuple[Tensor, ...] = (likelihood.reshape(leading), bound.reshape(leading))
        if return_log_var:  # detached: a view made under no_grad would still require grad
            out += (log_var.detach().reshape(*leading, self.action_dim),)
        return out

    @torch.no_grad()
    def bound_parts(self, state: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        """The two parts of ``forward``'s per-sample value, ``forward(s, u) = charge - payment``.

        With ``q(u | s) = N(mu(s), var(s))`` and a batch of ``B`` samples:
        ``charge_i = 1/2 sum_d [sum_j (u_jd - mu_d(s_i))^2] / ((B - 1) var_d(s_i))`` depends on
        the state alone (how far the predicted action lies from the batch's actions) and
        ``payment_i = 1/2 sum_d B (u_id - mu_d(s_i))^2 / ((B - 1) var_d(s_i))`` on how far the
        action lies from that prediction. A reward of ``-beta * CLUB`` therefore charges each
        state ``beta * charge`` and pays each action ``beta * payment``: a diagnostic for what
        the bonus rewards. Detached; shapes ``[*batch]``.

        Examples:
            >>> import torch
            >>> _ = torch.manual_seed(0)
            >>> club = CLUB(state_dim=6, action_dim=2)
            >>> state, action = torch.randn(32, 6), torch.randn(32, 2)
            >>> charge, payment = club.bound_parts(state, action)
            >>> torch.allclose(charge - payment, club(state, action), atol=1e-5)
            True
        """
        leading = self._checked(state, action, min_samples=2)
        action = action.reshape(-1, self.action_dim)
        mean, log_var = self.gaussian_params(state.reshape(-1, self.state_dim))
        batch, inv_var = action.shape[0], torch.exp(-log_var)
        charge = (0.5 * inv_var * self._squared_to_batch(action, mean)).sum(-1) / (batch - 1)
        payment = (0.5 * inv_var * (action - mean).pow(2)).sum(-1) * batch / (batch - 1)
        return charge.reshape(leading), payment.reshape(leading)

    @staticmethod
    def _squared_to_batch(action: Tensor, mean: Tensor) -> Tensor:
        """``sum_j (u_jd - mu_d(s_i))^2`` for every sample ``i`` and dimension ``d``, as
        ``sum_j (u_j - u_bar)^2 + B (u_bar - mu_i)^2`` (the centred form of
        ``S2 - 2 mu_i S1 + B mu_i^2``, to avoid cancellation)."""
        action_mean = action.mean(0)
        return (action - action_mean).pow(2).sum(0) + action.shape[0] * (action_mean - mean).pow(2)

    @staticmethod
    def _bound(action: Tensor, mean: Tensor, log_var: Tensor) -> Tensor:
        return CLUB._bound_of(action, mean, (action - mean).pow(2), torch.exp(-log_var))

    @staticmethod
    def _bound_of(action: Tensor, mean: Tensor, joint: Tensor, inv_var: Tensor) -> Tensor:
        """The per-sample bound from ``joint = (u_i - mu_i)^2`` and ``inv_var = exp(-log_var)``."""
        batch = action.shape[0]
        # The normalisation and log-variance terms cancel in the difference, and
        # sum_{j != i} (u_j - mu_i)^2 = sum_j (u_j - mu_i)^2 - (u_i - mu_i)^2.
        others = CLUB._squared_to_batch(action, mean) - joint
        return (0.5 * inv_var * (others / (batch - 1) - joint)).sum(-1)


class CategoricalCLUB(nn.Module):
    """CLUB upper bound of :math:`I(s; u)` for discrete joint actions (one categorical per agent).

    ``q(u | s) = prod_a Categorical(u^a; softmax(logits_a(s)))``: one network
    outputs the concatenated logits of all agents. :meth:`log_likelihood` is the
    joint log-likelihood (sum over agents) and the forward returns
    ``v_i = log q(u_i | s_i) - mean_{j != i} log q(u_j | s_i)`` in
    ``O(B * sum(action_sizes))``.

    ``action`` may be integer indices of shape ``[*batch, n_agents]`` or a
    concatenated one-hot (or any float) encoding of shape
    ``[*batch, sum(action_sizes)]``.

    Args:
        state_dim (int): size of the (joint) state ``s``.
        action_sizes (int or sequence of int): number of actions of each agent,
            e.g. ``[5, 5, 5]``; an ``int`` together with ``n_agents`` means
            ``[action_sizes] * n_agents``.

    Keyword Args:
        n_agents (int, optional): number of agents, required when
            ``action_sizes`` is an ``int``.
        hidden_dim (int, optional): hidden width. Defaults to ``32``.
        activation (type, optional): activation class. Defaults to
            :class:`torch.nn.LeakyReLU`.

    Examples:
        >>> import torch
        >>> _ = torch.manual_seed(0)
        >>> club = CategoricalCLUB(state_dim=6, action_sizes=[5, 5, 5])
        >>> state = torch.randn(32, 6)
        >>> index = torch.randint(5, (32, 3))
        >>> one_hot = torch.nn.functional.one_hot(index, 5).flatten(-2).float()
        >>> club(state, index).shape
        torch.Size([32])
        >>> torch.allclose(club(state, index), club(state, one_hot))
        True
        >>> CategoricalCLUB(6, 5, n_agents=3).action_sizes
        (5, 5, 5)
    """

    _offsets: Tensor  # registered buffers: each agent's first column, and its action count
    _sizes: Tensor

    def __init__(
        self,
        state_dim: int,
        action_sizes: int | Sequence[int],
        *,
        n_agents: int | None = None,
        hidden_dim: int = 32,
        activation: type[nn.Module] = nn.LeakyReLU,
    ):
        super().__init__()
        if isinstance(action_sizes, int) and not isinstance(action_sizes, bool):
            if n_agents is None:
                raise ValueError("`n_agents` is required when `action_sizes` is an int.")
            action_sizes = [action_sizes] * _check_positive_int("n_agents", n_agents)
        elif not isinstance(action_sizes, Sequence) or len(action_sizes) == 0:
            raise TypeError(f"`action_sizes` must be an int or a non-empty sequence of ints, got {action_sizes!r}.")
        elif n_agents is not None and n_agents != len(action_sizes):
            raise ValueError(f"`n_agents`={n_agents} does not match len(action_sizes)={len(action_sizes)}.")
        self.action_sizes = tuple(_check_positive_int("action_sizes[i]", n) for n in action_sizes)
        self.n_agents = len(self.action_sizes)
        self.action_dim = sum(self.action_sizes)
        self.state_dim = _check_positive_int("state_dim", state_dim)
        _check_positive_int("hidden_dim", hidden_dim)
        self.logits_net = _mlp(state_dim, hidden_dim, self.action_dim, activation)
        offsets = torch.tensor((0,) + self.action_sizes[:-1]).cumsum(0)
        self.register_buffer("_offsets", offsets, persistent=False)
        self.register_buffer("_sizes", torch.tensor(self.action_sizes), persistent=False)

    def log_probs(self, state: Tensor) -> Tensor:
        """Per-agent log-probabilities, concatenated: ``[*batch, sum(action_sizes)]``."""
        _check_input("state", state, self.state_dim)
        logits = self.logits_net(state).split(self.action_sizes, dim=-1)
        return torch.cat([chunk.log_softmax(-1) for chunk in logits], dim=-1)

    def _encode(self, action, dtype: torch.dtype) -> Tensor:
        """Turns ``action`` into a float ``[*batch, sum(action_sizes)]`` encoding."""
        if not isinstance(action, Tensor):
            raise TypeError(f"`action` must be a torch.Tensor, got {type(action).__name__}.")
        last = action.shape[-1] if action.ndim else None
        is_index = not action.is_floating_point() and action.dtype != torch.bool
        if is_index and last == self.n_agents:
            if ((action < 0) | (action >= self._sizes)).any():
                raise ValueError(
                    f"`action` indices must lie in [0, size) for action_sizes={self.action_sizes}, "
                    f"got values in [{int(action.min())}, {int(action.max())}]."
                )
            shape = (*action.shape[:-1], self.action_dim)
            encoding = torch.zeros(shape, dtype=dtype, device=action.device)
            return encoding.scatter_(-1, action.long() + self._offsets, 1.0)
        if last == self.action_dim:
            return action.to(dtype)
        raise ValueError(
            f"`action` must be integer indices of shape [*batch, {self.n_agents}] or a one-hot "
            f"encoding of shape [*batch, {self.action_dim}] (action_sizes={self.action_sizes}), "
            f"got shape {tuple(action.shape)} with dtype {action.dtype}."
        )

    def _checked(self, state: Tensor, action: Tensor, min_samples: int):
        _check_input("state", state, self.state_dim)
        encoding = self._encode(action, state.dtype)
        return encoding, _leading_shape(type(self).__name__, state, action, min_samples)

    def log_likelihood(self, state: Tensor, action: Tensor) -> Tensor:
        """Joint log-likelihood ``sum_a log q(u^a_i | s_i)``; shape ``[*batch]``."""
        encoding, _ = self._checked(state, action, min_samples=0)
        return (encoding * self.log_probs(state)).sum(-1)

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        return self.likelihood_and_bound(state, action, detach_bound=False)[1]

    def likelihood_and_bound(
        self, state: Tensor, action: Tensor, *, detach_bound: bool = True
    ) -> tuple[Tensor, Tensor]:
        """``(log_likelihood(s, u), forward(s, u).detach())`` from one pass of the network."""
        encoding, leading = self._checked(state, action, min_samples=2)
        encoding = encoding.reshape(-1, self.action_dim)
        log_probs = self.log_probs(state.reshape(-1, self.state_dim))
        joint = (encoding * log_probs).sum(-1)
        if detach_bound:
            log_probs = log_probs.detach()
        # sum_{j != i} log q(u_j | s_i) only needs the counts of the other samples' actions.
        others = encoding.sum(0) - encoding
        marginal = (others * log_probs).sum(-1) / (encoding.shape[0] - 1)
        bound = (joint.detach() if detach_bound else joint) - marginal
        return joint.reshape(leading), bound.reshape(leading)

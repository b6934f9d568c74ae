"""Environment factories: ``make_env(name, ...)`` gives a TorchRL env ready for PMIC.

Every env has one agent group, ``"agents"``, with ``("agents", "observation")``,
``("agents", "action")``, ``("agents", "reward")`` and group-level ``done`` /
``terminated`` / ``truncated`` flags, and reports time limits as truncation
(:class:`~torchrl.envs.StepCounter`), so TD targets bootstrap through them.
An environment of your own needs no change here: name its factory as
``"my_pkg.envs:make_env"`` (``env.name=my_pkg.envs:make_env`` in the examples), or register
it with :func:`register_env` (the repository's docs: "Adding an environment"). :func:`make_env`
checks every env, registered or not, before anything trains on it: the device
(:func:`check_device`), the factory's keywords (:data:`FACTORY_KEYWORDS`) and the entries the
examples read (:func:`check_env_contract`), each refusal one line.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
from collections.abc import Callable

from tensordict.utils import NestedKey
from torchrl.envs import Compose, DoubleToFloat, EnvBase, SerialEnv, StepCounter, TransformedEnv

from torchrl_pmic.envs.common import GroupDoneTransform

__all__ = [
    "CONTRACT",
    "ENVS",
    "EPISODE_METRICS",
    "FACTORY_KEYWORDS",
    "GROUP_DONE_FLAGS",
    "GroupDoneTransform",
    "check_device",
    "check_env_contract",
    "check_factory_keywords",
    "env_factory",
    "episode_metrics",
    "make_env",
    "make_vmas_env",
    "refused_keywords",
    "register_env",
    "required_keywords",
    "signature_of",
]

#: The registered environment factories, by name (:func:`register_env` adds one).
#:
#: :meta hide-value:
ENVS: dict[str, Callable[..., EnvBase]] = {}
#: The registered environments' episode metrics, by name (see :func:`episode_metrics`).
#:
#: :meta hide-value:
EPISODE_METRICS: dict[str, Callable] = {}


def register_env(name: str, *, metrics: Callable | None = None):
    """Decorator: registers ``factory(num_envs, seed, device, **kwargs) -> EnvBase`` under ``name``.

    Args:
        name (str): the name :func:`make_env` builds the environment by (the examples'
            ``env.name``).
        metrics (callable, optional): ``rollout -> {name: float}``, what the env reports about
            finished episodes beyond their return (see :func:`episode_metrics`).
    """

    def decorate(factory):
        ENVS[name] = factory
        if metrics is not None:
            EPISODE_METRICS[name] = metrics
        return factory

    return decorate


def env_factory(name: str) -> Callable[..., EnvBase]:
    """The factory ``name`` names: a registered one (:data:`ENVS`), or one of your own as ``"module:function"``.

    ``"my_pkg.envs:make_env"`` imports ``my_pkg.envs`` and takes its ``make_env``, as Hydra's
    ``_target_`` does; the part after the colon may be dotted (``"my_pkg.envs:Tasks.build"``).

    Args:
        name (str): a key of :data:`ENVS`, or ``"module:function"``.

    Raises:
        ValueError: one line: ``name`` is not registered, or its module cannot be imported
            (with the import's own error), or has no such attribute, or that is not callable.

    Examples:
        >>> env_factory("predator_prey") is ENVS["predator_prey"]
        True
        >>> env_factory("torchrl_pmic.envs:make_vmas_env") is make_vmas_env
        True
        >>> env_factory("torchrl_pmic.envs:make_vmas_envs")
        Traceback (most recent call last):
        ...
        ValueError: 'torchrl_pmic.envs:make_vmas_envs': the module torchrl_pmic.envs has no make_vmas_envs
    """
    if ":" not in name:
        if name not in ENVS:
            raise ValueError(
                f"unknown environment {name!r}: the registered ones are {sorted(ENVS)}; "
                f"name a factory of your own as 'module:function' (e.g. 'my_pkg.envs:make_env')"
            )
        return ENVS[name]
    module_name, _, attribute = name.partition(":")
    if not module_name or not attribute or ":" in attribute:
        raise ValueError(f"{name!r}: a factory is named as 'module:function', e.g. 'my_pkg.envs:make_env'")
    try:
        factory = importlib.import_module(module_name)
    except ImportError as err:  # the module, or one it imports
        raise ValueError(f"{name!r}: cannot import {module_name} ({type(err).__name__}: {err})") from None
    where = f"the module {module_name}"
    for part in attribute.split("."):
        if not hasattr(factory, part):
            raise ValueError(f"{name!r}: {where} has no {part}")
        factory, where = getattr(factory, part), f"{where}.{part}"
    if not callable(factory):
        raise ValueError(
            f"{name!r}: {attribute} is not a function that builds an env but a value of type {type(factory).__name__}"
        )
    return factory


def episode_metrics(name: str) -> Callable | None:
    """The env's episode metrics, ``rollout -> {name: float}``, or ``None`` if it has none.

    Wildlife Rescue reports the fraction of ended episodes in each joint behaviour
    (``tiger_tiger``, ``deer_deer``, ``cat_cat``, ``other``). A factory of your own
    (``"module:function"``) has the metrics it was registered with, if it was.

    Examples:
        >>> episode_metrics("vmas_simple_spread") is None
        True
    """
    factory = env_factory(name)
    registered = next((key for key, value in ENVS.items() if value is factory), None)
    return EPISODE_METRICS.get(registered) if registered is not None else None


def _wildlife_behaviours(rollout) -> dict[str, float]:
    from torchrl_pmic.envs.wildlife_rescue import behaviour_fractions

    return {name.replace("/", "_"): value for name, value in behaviour_fractions(rollout).items()}


def make_env(name: str, *, num_envs: int = 1, seed: int = 0, device: str = "cpu", **kwargs) -> EnvBase:
    """Builds the environment registered as ``name``, or the one a factory of your own builds.

    A factory of your own (``name="my_pkg.envs:make_env"``, see :func:`env_factory`) is called
    as the registered ones are, with the keywords ``num_envs``, ``seed`` and ``device`` and
    ``kwargs``. Before the call the device is checked (:func:`check_device`) and the factory's
    signature for those three keywords; the env it returns, registered or not, is checked for
    what every example reads (:func:`check_env_contract`): the agent group ``"agents"``
    (``("agents", "observation")``, ``("agents", "action")``, ``("agents", "reward")``) and the
    root ``done`` flag.

    Args:
        name (str): one of :data:`ENVS` (``"vmas_simple_spread"``, ``"cooperative_navigation"``,
            ``"mpe2_simple_spread"``, ...), or ``"module:function"``.

    Keyword Args:
        num_envs (int): vectorised environments (the env's batch size). Defaults to 1.
        seed (int): the seed. Defaults to 0.
        device (str): the device. Defaults to ``"cpu"``.
        **kwargs: passed to the factory (e.g. ``n_agents``, ``max_steps``).

    Raises:
        ValueError: one line: see :func:`env_factory` and :func:`check_device`; or the factory
            takes no ``num_envs``, ``seed`` or ``device`` keyword, or returned something other
            than a TorchRL env, or one without what the examples read.
        ModuleNotFoundError: a registered environment's library is not installed; the message
            names the extra that installs it (``pip install "torchrl-pmic[vmas]"``).

    Examples:
        >>> from torchrl_pmic.envs import make_env
        >>> env = make_env("vmas_simple_spread", num_envs=4, max_steps=25)
        >>> env.rollout(3)["next", "agents", "done"].shape
        torch.Size([4, 3, 3, 1])
    """
    factory = env_factory(name)
    check_device(device)
    check_factory_keywords(name, factory)
    env = factory(num_envs=num_envs, seed=seed, device=device, **kwargs)
    check_env_contract(name, env)
    return env


#: the keywords every env factory is called with
FACTORY_KEYWORDS = ("num_envs", "seed", "device")
#: what every example reads of an env, ``(spec, key)``: the agent group's observation, action and reward, and the
#: root done flag (D+ and D- end an episode on it, and the run counts finished episodes by it)
CONTRACT: tuple[tuple[str, NestedKey], ...] = (
    ("full_observation_spec", ("agents", "observation")),
    ("full_action_spec", ("agents", "action")),
    ("full_reward_spec", ("agents", "reward")),
    ("full_done_spec", "done"),
)
#: the group's done and terminated flags, which MADDPG's ``DDPGLoss`` and MASAC's ``SACLoss`` read beside the
#: agents' rewards (``("next", "agents", "done")``, ``("next", "agents", "terminated")``)
GROUP_DONE_FLAGS: tuple[tuple[str, NestedKey], ...] = (
    ("full_done_spec", ("agents", "done")),
    ("full_done_spec", ("agents", "terminated")),
)
_FLAGS = ("done", "terminated", "truncated")


def check_env_contract(name: str, env, reads=CONTRACT, *, reader: str = "the examples") -> None:
    """Checks that ``env`` has the entries ``reads`` names, in its specs; one line naming what is missing and the fix.

    Args:
        name (str): the env's name, as the message gives it (``"my_pkg.envs:make_env"``).
        env: what the factory returned.
        reads: ``(spec, key)`` pairs, e.g. ``("full_done_spec", ("agents", "done"))``. Defaults to
            :data:`CONTRACT`; :data:`GROUP_DONE_FLAGS` are the group flags MADDPG and MASAC read. A group's
            flag must have the shape of the group's reward.
        reader (str): who reads them, as the message says (``"MADDPG's DDPGLoss"``).

    Raises:
        ValueError: one line: ``env`` is not a TorchRL env, or it lacks an entry, or a group flag's shape
            is not the group reward's.

    Examples:
        >>> from torchrl.envs.libs.vmas import VmasEnv
        >>> env = VmasEnv("simple_spread", num_envs=2, n_agents=3)
        >>> check_env_contract("VmasEnv", env)  # the group's observation, action, reward; the root done
        >>> check_env_contract("VmasEnv", env, GROUP_DONE_FLAGS, reader="MADDPG's DDPGLoss")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: 'VmasEnv' returned an env without ('agents', 'done'), ('agents', 'terminated') in its ...
        >>> env = env.append_transform(GroupDoneTransform("agents", n_agents=3))  # a TransformedEnv around it
        >>> check_env_contract("VmasEnv", env, GROUP_DONE_FLAGS, reader="MADDPG's DDPGLoss")
    """
    if not isinstance(env, EnvBase):
        raise ValueError(f"{name!r} returned a {type(env).__name__}, expected a TorchRL env (torchrl.envs.EnvBase)")
    for spec_name in dict.fromkeys(spec for spec, _ in reads):
        spec = getattr(env, spec_name)
        keys = list(spec.keys(True, True))
        missing = [key for spec_of, key in reads if spec_of == spec_name and key not in keys]
        if missing:
            raise ValueError(
                f"{name!r} returned an env without {', '.join(map(repr, missing))} in its {spec_name} "
                f"(it has {sorted(map(str, keys))}); {_fix(missing, env, reader)}"
            )
        for key in (key for spec_of, key in reads if spec_of == spec_name):
            if not (isinstance(key, tuple) and len(key) == 2 and key[1] in _FLAGS):
                continue
            reward_key = (key[0], "reward")
            if reward_key not in env.full_reward_spec.keys(True, True):
                continue
            flag, reward = spec[key].shape, env.full_reward_spec[reward_key].shape
            if flag != reward:
                raise ValueError(
                    f"{name!r} returned an env whose {key!r} has the shape {list(flag)} in its {spec_name}, "
                    f"not that of {reward_key!r}, {list(reward)}, as {reader} reads them: "
                    f"{_group_done_fix(key[0], env)}"
                )


def _fix(missing: list, env, reader: str) -> str:
    """What the message of :func:`check_env_contract` says to do about ``missing``."""
    first = missing[0]
    read = " and ".join(repr(("next", *key) if isinstance(key, tuple) else ("next", key)) for key in missing)
    verb = "are" if len(missing) > 1 else "is"
    if isinstance(first, tuple) and first[-1] in _FLAGS:
        return f"{read} {verb} read by {reader} beside the agents' reward: {_group_done_fix(first[0], env)}"
    if not isinstance(first, tuple) and first in _FLAGS:
        return f"{read} {verb} read by {reader}: report the flag at the env's root (docs/adding-an-environment.md)"
    return "the examples read one agent group 'agents' (docs/adding-an-environment.md)"


def _group_done_fix(group: str, env) -> str:
    reward_key = (group, "reward")
    n_agents = (
        env.full_reward_spec[reward_key].shape[-2] if reward_key in env.full_reward_spec.keys(True, True) else "N"
    )
    return (
        f"append GroupDoneTransform({group!r}, n_agents={n_agents}) (torchrl_pmic.envs) to the env the factory "
        f"returns, or build it with make_vmas_env (docs/adding-an-environment.md)"
    )


def check_factory_keywords(name: str, factory: Callable) -> None:
    """Checks that ``factory`` takes the keywords every env factory is called with (:data:`FACTORY_KEYWORDS`).

    Raises:
        ValueError: one line naming those it does not take, and the signature it should have.

    Examples:
        >>> def make_task(*, num_envs, device):
        ...     pass
        >>> check_factory_keywords("my_pkg.envs:make_task", make_task)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: 'my_pkg.envs:make_task' takes no seed keyword, which every env factory is called with: ...
    """
    refused = refused_keywords(factory, FACTORY_KEYWORDS)
    if refused:
        raise ValueError(
            f"{name!r} takes no {_and(refused)} keyword{'s' if len(refused) > 1 else ''}, which every env factory is "
            f"called with: define it as def {_name_of(factory)}(*, num_envs, seed, device, **kwargs) "
            f"(its signature is {signature_of(factory)}; docs/adding-an-environment.md)"
        )


def refused_keywords(factory: Callable, keywords) -> list[str]:
    """Those of ``keywords`` that ``factory`` cannot be called with by name (it has no such parameter and
    no ``**kwargs``); none where its signature cannot be read.

    Examples:
        >>> refused_keywords(lambda *, num_envs, device: None, FACTORY_KEYWORDS)
        ['seed']
        >>> refused_keywords(lambda **kwargs: None, FACTORY_KEYWORDS)
        []
    """
    parameters = _parameters(factory)
    if parameters is None or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return []
    named = {p.name for p in parameters if p.kind in (inspect.Parameter.KEYWORD_ONLY, _POSITIONAL_OR_KEYWORD)}
    return [keyword for keyword in keywords if keyword not in named]


def required_keywords(factory: Callable) -> list[str]:
    """The parameters ``factory`` needs (no default) and that can be passed by name; none where its
    signature cannot be read.

    Examples:
        >>> required_keywords(lambda scenario, *, num_envs, seed=0, **kwargs: None)
        ['scenario', 'num_envs']
    """
    parameters = _parameters(factory) or []
    return [
        p.name
        for p in parameters
        if p.default is inspect.Parameter.empty and p.kind in (inspect.Parameter.KEYWORD_ONLY, _POSITIONAL_OR_KEYWORD)
    ]


_POSITIONAL_OR_KEYWORD = inspect.Parameter.POSITIONAL_OR_KEYWORD


def _parameters(factory: Callable) -> list[inspect.Parameter] | None:
    try:
        return list(inspect.signature(factory).parameters.values())
    except (TypeError, ValueError):  # a builtin, or a callable Python cannot read the signature of
        return None


def signature_of(factory: Callable) -> str:
    """``name(parameters)`` of ``factory``, as the messages give it (its name alone where Python cannot read it)."""
    try:
        return f"{_name_of(factory)}{inspect.signature(factory)}"
    except (TypeError, ValueError):
        return _name_of(factory)


def _name_of(factory: Callable) -> str:
    return getattr(factory, "__name__", type(factory).__name__)


def _and(words) -> str:
    """``["a", "b", "c"]`` -> ``"a, b and c"``."""
    words = list(words)
    return " and ".join([", ".join(words[:-1]), words[-1]] if len(words) > 1 else words)


def check_device(device) -> None:
    """Checks that torch can use ``device`` here; one line that says what is missing and to use ``device=cpu``.

    Args:
        device (str or torch.device): e.g. ``"cpu"``, ``"cuda"``, ``"cuda:1"``, ``"mps"``.

    Raises:
        ValueError: one line: torch does not know the device, or this torch has no CUDA (a CPU-only build)
            or sees no GPU, or fewer than the index asks for, or the device cannot be used here.

    Examples:
        >>> check_device("cpu")
        >>> check_device("gpu")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: device='gpu': not a device torch knows (...); use device=cpu or device=cuda
    """
    import torch

    where = f"device={str(device)!r}"
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{where}: not a device torch knows ({first}); use device=cpu or device=cuda") from None
    if dev.type == "cpu":
        return
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            if torch.version.cuda is None:
                why = f"this torch ({torch.__version__}) is built without CUDA"
            else:
                why = f"torch {torch.__version__} (CUDA {torch.version.cuda}) sees no CUDA GPU here"
            raise ValueError(f"{where}: {why}; use device=cpu")
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            raise ValueError(
                f"{where}: torch sees {count} CUDA device{'s' if count != 1 else ''} here "
                f"(cuda:0{f' to cuda:{count - 1}' if count > 1 else ''}); use one of them, or device=cpu"
            )
        return
    if dev.type == "mps":
        mps = getattr(torch.backends, "mps", None)
        if mps is None or not mps.is_available():
            raise ValueError(f"{where}: MPS (Apple's GPUs) is not available to this torch here; use device=cpu")
        return
    try:
        torch.empty(0, device=dev)
    except (RuntimeError, AssertionError, AttributeError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{where}: this torch cannot use it here ({first}); use device=cpu") from None


def _require(what: str, library: str, extra: str, *modules: str) -> None:
    """Raises ``ModuleNotFoundError`` (an ``ImportError``) naming the extra to install where one of
    ``modules`` is not installed: ``what`` needs ``library``, which the extra ``extra`` installs.

    Examples:
        >>> _require("vmas_simple_spread", "VMAS", "vmas", "torch")  # installed: nothing to say
        >>> _require("vmas_simple_spread", "VMAS", "vmas", "no_such_module")
        Traceback (most recent call last):
        ...
        ModuleNotFoundError: vmas_simple_spread needs VMAS: pip install "torchrl-pmic[vmas]"
    """
    for module in modules:
        if importlib.util.find_spec(module) is None:
            raise ModuleNotFoundError(f'{what} needs {library}: pip install "torchrl-pmic[{extra}]"', name=module)


# what _require says of each extra's environments: the library in words, the extra, the modules it installs
_VMAS = ("VMAS", "vmas", "vmas")
_MPE = ("PettingZoo's MPE (mpe2)", "mpe", "pettingzoo", "mpe2")
_MUJOCO = ("MA-MuJoCo (Gymnasium-Robotics)", "mujoco", "pettingzoo", "mujoco", "gymnasium", "gymnasium_robotics")


def make_vmas_env(scenario, *, num_envs, seed, device, n_agents, max_steps, continuous_actions=True, **scenario_kwargs):
    """A VMAS env that keeps this package's contract: truncation at ``max_steps``, group dones.

    Args:
        scenario (str or ~vmas.simulator.scenario.BaseScenario): a VMAS scenario name or instance.

    Keyword Args:
        num_envs (int): as in :func:`make_env`.
        seed (int): as in :func:`make_env`.
        device (str): as in :func:`make_env`.
        n_agents (int): the number of agents (a scenario kwarg of VMAS's MPE tasks).
        max_steps (int): the episode length, applied by :class:`~torchrl.envs.StepCounter`.
        continuous_actions (bool): forces in ``[-1, 1]^2`` (default), or VMAS's five discrete
            moves as integer actions (for QMIX).
        **scenario_kwargs: passed to the scenario.

    Examples:
        >>> env = make_vmas_env("simple_spread", num_envs=2, seed=0, device="cpu", n_agents=3, max_steps=4)
        >>> env.rollout(4)["next", "truncated"][:, -1].all()
        tensor(True)
    """
    _require("make_vmas_env", *_VMAS)
    from torchrl.envs.libs.vmas import VmasEnv

    env = VmasEnv(
        scenario,
        num_envs=num_envs,
        continuous_actions=continuous_actions,
        seed=seed,
        device=device,
        n_agents=n_agents,
        **scenario_kwargs,
    )
    env = TransformedEnv(env, StepCounter(max_steps))
    env.append_transform(GroupDoneTransform("agents", n_agents=n_agents))
    return env


@register_env("vmas_simple_spread")
def vmas_simple_spread(*, num_envs, seed, device, n_agents: int = 3, max_steps: int = 25, **scenario):
    """VMAS simple_spread (cooperative navigation), vectorised, continuous actions.

    Built without VMAS's own ``max_steps`` (which VMAS reports as ``terminated``);
    :class:`~torchrl.envs.StepCounter` adds the limit as truncation instead.
    """
    _require("vmas_simple_spread", *_VMAS)
    return make_vmas_env(
        "simple_spread", num_envs=num_envs, seed=seed, device=device, n_agents=n_agents, max_steps=max_steps, **scenario
    )


# The paper's tasks have submodules of their own (torchrl_pmic.envs.predator_prey, ...): their factories are
# named make_<task>, since a function named <task> would be replaced by its submodule once that is imported.
@register_env("cooperative_navigation")
def make_cooperative_navigation(*, num_envs, seed, device, n_agents: int = 3, max_steps: int = 25, **scenario):
    """Cooperative Navigation with the paper's team reward (see
    :mod:`torchrl_pmic.envs.cooperative_navigation`), on VMAS."""
    _require("cooperative_navigation", *_VMAS)
    from torchrl_pmic.envs.cooperative_navigation import CooperativeNavigation

    return make_vmas_env(
        CooperativeNavigation(),
        num_envs=num_envs,
        seed=seed,
        device=device,
        n_agents=n_agents,
        max_steps=max_steps,
        **scenario,
    )


@register_env("predator_prey")
def make_predator_prey(*, num_envs, seed, device, n_agents: int = 3, max_steps: int = 25, **scenario):
    """Predator-Prey from the paper (see :mod:`torchrl_pmic.envs.predator_prey`): ``n_agents``
    learning predators, one scripted prey, partial observation, +10 per contact; on VMAS."""
    _require("predator_prey", *_VMAS)
    from torchrl_pmic.envs.predator_prey import PredatorPrey

    return make_vmas_env(
        PredatorPrey(), num_envs=num_envs, seed=seed, device=device, n_agents=n_agents, max_steps=max_steps, **scenario
    )


@register_env("wildlife_rescue", metrics=_wildlife_behaviours)
def make_wildlife_rescue(*, num_envs, seed, device, n_agents: int = 2, max_steps: int = 60, **scenario):
    """Wildlife Rescue, the paper's motivating example (see :mod:`torchrl_pmic.envs.wildlife_rescue`):
    two rescuers, a tiger, a deer and a cat, the paper's end-of-episode reward matrix, ``T_c = 8``,
    ``T = max_steps = 60``; on VMAS. The final step is a termination (the game is over)."""
    _require("wildlife_rescue", *_VMAS)
    from torchrl_pmic.envs.wildlife_rescue import WildlifeRescue

    return make_vmas_env(
        WildlifeRescue(),
        num_envs=num_envs,
        seed=seed,
        device=device,
        n_agents=n_agents,
        max_steps=max_steps,
        episode_length=max_steps,
        **scenario,
    )


def _halfcheetah(agent_conf, *, num_envs, seed, device, n_agents=None, max_steps: int = 1000, agent_obsk: int = 0):
    _require(f"halfcheetah_{agent_conf}", *_MUJOCO)
    from torchrl_pmic.envs.mamujoco import halfcheetah

    if num_envs == 1:
        env = halfcheetah(agent_conf, seed=seed, device=device, agent_obsk=agent_obsk)
    else:
        env = SerialEnv(
            num_envs,
            [
                lambda i=i: halfcheetah(agent_conf, seed=seed + i, device=device, agent_obsk=agent_obsk)
                for i in range(num_envs)
            ],
        )
    if n_agents is not None and env.full_action_spec["agents", "action"].shape[-2] != n_agents:
        raise ValueError(
            f"HalfCheetah {agent_conf} has {env.full_action_spec['agents', 'action'].shape[-2]} "
            f"agents, got n_agents={n_agents}."
        )
    # MaMuJoCo speaks float64; MuJoCo's own limit (1000 steps) is a truncation already, and
    # the counter enforces max_steps too.
    return TransformedEnv(env, Compose(DoubleToFloat(), StepCounter(max_steps)))


@register_env("halfcheetah_2x3")
def halfcheetah_2x3(*, num_envs, seed, device, **kwargs):
    """MA-MuJoCo HalfCheetah, two agents of three joints, ``agent_obsk=0`` (see :mod:`torchrl_pmic.envs.mamujoco`)."""
    return _halfcheetah("2x3", num_envs=num_envs, seed=seed, device=device, **kwargs)


@register_env("halfcheetah_6x1")
def halfcheetah_6x1(*, num_envs, seed, device, **kwargs):
    """MA-MuJoCo HalfCheetah, six agents of one joint, ``agent_obsk=0``."""
    return _halfcheetah("6x1", num_envs=num_envs, seed=seed, device=device, **kwargs)


@register_env("mpe2_simple_spread")
def mpe2_simple_spread(
    *, num_envs, seed, device, n_agents: int = 3, max_steps: int = 25, continuous_actions: bool = True, **kwargs
):
    """PettingZoo MPE simple_spread (the ``mpe2`` package) through ``PettingZooWrapper``.

    One group ``"agents"``; the global ``"state"`` is the env's own. ``num_envs > 1``
    runs copies in a :class:`~torchrl.envs.SerialEnv`.
    """
    _require("mpe2_simple_spread", *_MPE)
    from mpe2 import simple_spread_v3
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import MarlGroupMapType

    def one(offset: int = 0):
        return PettingZooWrapper(
            simple_spread_v3.parallel_env(
                N=n_agents, max_cycles=max_steps, continuous_actions=continuous_actions, **kwargs
            ),
            group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
            return_state=True,
            seed=seed + offset,
            device=device,
        )

    if num_envs == 1:
        env = one()
    else:
        env = SerialEnv(num_envs, [lambda i=i: one(i) for i in range(num_envs)])
    # PettingZoo truncates at max_cycles itself; the counter keeps the step index.
    return TransformedEnv(env, StepCounter(max_steps))


def _starcraft_missing() -> str | None:
    """What SMACv2 lacks here, in words, or ``None`` when it can run."""
    import importlib.util
    import os
    from pathlib import Path

    if importlib.util.find_spec("smacv2") is None:
        return "the smacv2 package is not installed (pip install git+https://github.com/oxwhirl/smacv2)"
    sc2 = Path(os.environ.get("SC2PATH", Path.home() / "StarCraftII"))
    if not (sc2 / "Versions").is_dir():
        return f"StarCraft II is not installed (no {sc2 / 'Versions'}; set SC2PATH to its folder)"
    return None


@register_env("smacv2")
def smacv2(
    *,
    num_envs,
    seed,
    device,
    map: str | None = None,
    n_agents=None,
    max_steps=None,
    continuous_actions: bool = False,
    **kwargs,
):
    """SMACv2 through TorchRL's ``SMACv2Env`` (discrete actions, for QMIX).

    Needs StarCraft II and the ``smacv2`` package, neither of which installs from PyPI;
    without them this raises one ``RuntimeError`` saying which is missing.
    ``n_agents`` and ``max_steps`` are the map's own and are not overridden.
    """
    missing = _starcraft_missing()
    if missing is not None:
        raise RuntimeError(f"env=smacv2 needs StarCraft II and smacv2: {missing}.")
    if continuous_actions:
        raise ValueError("env=smacv2 has discrete actions only; use examples/qmix_pmic.py.")
    from torchrl.envs.libs.smacv2 import SMACv2Env

    if num_envs != 1:
        env = SerialEnv(
            num_envs,
            [lambda i=i: SMACv2Env(map_name=map, seed=seed + i, device=device, **kwargs) for i in range(num_envs)],
        )
    else:
        env = SMACv2Env(map_name=map, seed=seed, device=device, **kwargs)
    return TransformedEnv(env, StepCounter())

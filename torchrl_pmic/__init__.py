"""torchrl-pmic: PMIC (Progressive Mutual Information Collaboration) for TorchRL."""

from importlib import metadata as _metadata

from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.entries import joint_entry
from torchrl_pmic.estimators import CLUB, MINE, CategoricalCLUB
from torchrl_pmic.objectives import CLUBLoss, DualMILoss, MINELoss
from torchrl_pmic.transforms import PMICRewardTransform
from torchrl_pmic.writers import TopReturnWriter

__all__ = [
    "CLUB",
    "CLUBLoss",
    "CategoricalCLUB",
    "DualMILoss",
    "DualProgressiveReplayBuffer",
    "MINE",
    "MINELoss",
    "PMICRewardTransform",
    "TopReturnWriter",
    "joint_entry",
]

try:  # the one version is pyproject.toml's, as installed
    __version__ = _metadata.version("torchrl-pmic")
except _metadata.PackageNotFoundError:  # a source tree on the path, not installed
    __version__ = "0+unknown"

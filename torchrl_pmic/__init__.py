"""torchrl-pmic: PMIC (Progressive Mutual Information Collaboration) for TorchRL."""
from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.writers import TopReturnWriter

__all__ = ["DualProgressiveReplayBuffer", "TopReturnWriter"]
__version__ = "0.1.0.dev0"

# Weights & Biases, offline unless logger.mode=online
backend: wandb
mode: offline

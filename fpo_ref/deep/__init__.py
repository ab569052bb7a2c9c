"""The deep layer: the PyTorch FPO agent, its baselines and its environments."""

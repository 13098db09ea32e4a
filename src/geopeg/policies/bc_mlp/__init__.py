"""BC-MLP: per-frame features -> MLP ``hidden`` (paper: [1024, 1024]) -> action."""

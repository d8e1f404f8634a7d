"""``morph run``: the optimisation engine, checkpoints, outputs, editing."""

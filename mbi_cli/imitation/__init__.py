"""Model-based imitation: the reference model, the inverse model and Algorithm 3."""

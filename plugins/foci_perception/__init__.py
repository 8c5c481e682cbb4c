"""Object pose estimators: ground truth, model-based registration, and noise injection."""

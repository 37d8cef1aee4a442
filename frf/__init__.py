"""Non-parametric frequency-response estimation (numpy/scipy only)."""

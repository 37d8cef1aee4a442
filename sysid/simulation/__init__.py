"""Simulated sine-sweep experiments (paper, section II-B); public names in :mod:`sysid.simulate`."""

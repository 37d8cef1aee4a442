"""Tier (d): invariants of frf.estimate and FRF (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import frf

seeds = st.integers(min_value=0, max_value=2**31 - 1)


@settings(max_examples=30, deadline=None)
@given(seed=seeds, a=st.floats(0.01, 100.0), b=st.floats(-100.0, 100.0).filter(
    lambda v: abs(v) > 1e-3), nperseg=st.integers(16, 256))
def test_scaling_invariance_and_coherence_range(seed, a, b, nperseg):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(1024)
    y = rng.standard_normal((1024, 2)) + u[:, None]
    h = frf.estimate(u, y, 10.0, nperseg=nperseg)
    hs = frf.estimate(a * u, b * y, 10.0, nperseg=nperseg)
    np.testing.assert_allclose(hs.response, b / a * h.response, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(hs.coherence, h.coherence, rtol=1e-9, atol=1e-12)
    assert np.all(h.coherence >= -1e-12) and np.all(h.coherence <= 1 + 1e-12)
    # |H1| = coherence * |H2| identically (hence |H1| <= |H2|)
    h2 = frf.estimate(u, y, 10.0, nperseg=nperseg, estimator="H2")
    np.testing.assert_allclose(np.abs(h.response), h.coherence * np.abs(h2.response),
                               rtol=1e-9, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=seeds, n_out=st.integers(1, 3), n_freq=st.integers(1, 40))
def test_save_load_round_trip(tmp_path_factory, seed, n_out, n_freq):
    rng = np.random.default_rng(seed)
    f = np.cumsum(rng.random(n_freq) + 1e-3)
    resp = rng.standard_normal((n_out, 1, n_freq)) + 1j * rng.standard_normal((n_out, 1, n_freq))
    h = frf.FRF(f, resp, coherence=rng.random(resp.shape), n_averages=int(rng.integers(1, 99)),
                output_names=[f"o{i}" for i in range(n_out)],
                response_variance=rng.random(resp.shape))
    path = tmp_path_factory.mktemp("rt") / "h.npz"
    h.save(path)
    back = frf.load(path)
    np.testing.assert_array_equal(back.response, h.response)
    np.testing.assert_array_equal(back.coherence, h.coherence)
    np.testing.assert_array_equal(back.response_variance, h.response_variance)
    assert back.output_names == h.output_names and back.n_averages == h.n_averages


@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_select_then_index_commutes(seed):
    rng = np.random.default_rng(seed)
    f = np.linspace(0.1, 10.0, 30)
    h = frf.FRF(f, rng.standard_normal((3, 1, 30)) + 0j, output_names=["a", "b", "c"])
    lo, hi = np.sort(rng.uniform(0.1, 10.0, 2))
    if not np.any((f >= lo) & (f <= hi)):
        return
    np.testing.assert_array_equal(h.select(lo, hi)["b"].response, h["b"].select(lo, hi).response)

"""Table IV weights, their transfer functions, and the tuned sets."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.controllers.weights import (
    EPAS_WEIGHTS,
    FFB_WEIGHTS,
    HinfWeights,
    paper_weights,
    tuned_weights,
)
from sysid.errors import ParameterError


def test_table_iv_values():
    assert (EPAS_WEIGHTS.w_z1, EPAS_WEIGHTS.w_z2, EPAS_WEIGHTS.T_pu) == (10178.0, 9.15, 0.05)
    assert (FFB_WEIGHTS.w_z1, FFB_WEIGHTS.w_zd, FFB_WEIGHTS.T_p2) == (107.95, 0.50, 1.0)
    assert paper_weights("EPAS") is EPAS_WEIGHTS


@pytest.mark.parametrize("w", [EPAS_WEIGHTS, FFB_WEIGHTS])
def test_responses_by_hand(w):
    f = np.array([0.01, 1.0, 100.0])
    s = 2j * np.pi * f
    np.testing.assert_allclose(w.response("W_f", f), s / (1 + w.T_f * s), rtol=1e-14)
    np.testing.assert_allclose(w.response("W_z1", f),
                               w.w_z1 * (1 + w.T_z1 * s) ** 2 / (1 + w.T_p1 * s) ** 2, rtol=1e-13)
    np.testing.assert_allclose(w.response("W_z2", f),
                               -w.w_z2 * (1 + w.T_z2 * s) / (1 + w.T_p2 * s), rtol=1e-14)
    # D12 of eq. 16 = high-frequency gain of W_zu
    np.testing.assert_allclose(abs(w.response("W_zu", [1e7])[0]), w.w_zu * w.T_zu / w.T_pu,
                               rtol=1e-6)


def test_tuned_sets_are_rescaled_table_iv():
    t = tuned_weights("epas")
    np.testing.assert_allclose(t.w_z1, 5 * EPAS_WEIGHTS.w_z1, rtol=1e-15)
    np.testing.assert_allclose(t.w_z2, 0.3 * EPAS_WEIGHTS.w_z2, rtol=1e-15)
    assert t.w_int == 100.0 and t.name == "tuned"
    assert tuned_weights("ffb").w_int == 0.0


def test_validation_and_mapping_roundtrip():
    with pytest.raises(ParameterError):
        EPAS_WEIGHTS.replace(T_f=-1.0)
    with pytest.raises(ParameterError):
        EPAS_WEIGHTS.scaled(nope=2.0)
    d = EPAS_WEIGHTS.as_dict()
    assert HinfWeights.from_mapping(d) == EPAS_WEIGHTS
    d.pop("w_z1")
    with pytest.raises(ParameterError):
        HinfWeights.from_mapping(d)

"""``FrfNoise.line_cov``: a noise covariance that changes line by line across a window."""

import dataclasses

import numpy as np
import pytest

from sysid.errors import FitError
from sysid.identification import FitData, SteeringGreyBox, fit
from sysid.identification.data import FrfNoise
from sysid.system.presets import FFB

CH = ("G23", "G33", "G43")


def _windowed(line_cov=None):
    """Two points on windows of three lines (first lines 0 and 1), two sources."""
    a = np.array([[0.5, 1.0, -0.5j], [1.0, 0.25, 0.5]], dtype=complex)
    mixing = np.broadcast_to(np.eye(2, dtype=complex), (2, 2, 2)).copy()
    src = np.broadcast_to(np.diag([1.0, 4.0]).astype(complex)[..., None], (2, 2, 2)).copy()
    return FrfNoise(("a", "b"), np.array([1.0, 2.0]), np.array([0, 1]), a, mixing, src,
                    np.full(2, np.inf), "given", line_cov=line_cov)


def test_line_covariance_is_summed_over_each_window_with_its_influence():
    """Cov(Ĝ_p) = Σ_j |a_p(j)|² Σ(l_p + j): constant lines give the per-point form;
    lines that differ give the hand-summed one."""
    const = np.broadcast_to(np.diag([1.0, 4.0]).astype(complex)[..., None], (2, 2, 4)).copy()
    np.testing.assert_allclose(_windowed(const).covariance(), _windowed().covariance())
    scale = np.array([1.0, 2.0, 3.0, 4.0])
    varying = const * scale
    C = _windowed(varying).covariance()
    # point 0: lines 0, 1, 2 with |a|² = 0.25, 1, 0.25; point 1: lines 1, 2, 3
    want0 = 0.25 * 1.0 + 1.0 * 2.0 + 0.25 * 3.0
    want1 = 1.0 * 2.0 + 0.0625 * 3.0 + 0.25 * 4.0
    np.testing.assert_allclose(np.real(C[0, 0]), [want0, want1])
    np.testing.assert_allclose(np.real(C[1, 1]), [4.0 * want0, 4.0 * want1])
    with pytest.raises(FitError, match="line_cov"):
        _windowed(varying[..., :3])  # point 1's window reaches line 3


def test_fit_takes_the_line_covariance_as_it_takes_the_per_point_one():
    """Independent points (one line each) whose line covariance is their own covariance:
    the same standard errors as from ``source_cov``, for either level of the noise
    (twice it: other bars, the same as the per-point form's)."""
    f = np.logspace(np.log10(0.5), np.log10(15.0), 120)
    H = SteeringGreyBox.create(FFB).frequency_response(FFB.as_dict(), f, CH)
    C = np.zeros((3, 3, f.size), dtype=complex)
    for i in range(3):
        C[i, i] = 1e-6 * np.abs(H[i]) ** 2
    rng = np.random.default_rng(2)
    noisy = H + np.sqrt(np.real(np.einsum("iip->ip", C)) / 2) * (
        rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    data = FitData.from_arrays(f, dict(zip(CH, noisy, strict=True)))
    noise = FrfNoise.independent(CH, f, C, np.inf, "given")
    model = SteeringGreyBox.create(FFB)
    plain = fit(data.replace(noise=noise), model=model)
    lines = fit(data.replace(noise=dataclasses.replace(noise, line_cov=C, line_first=0)),
                model=model)
    double = fit(data.replace(noise=dataclasses.replace(noise, line_cov=2 * C, line_first=0)),
                 model=model)
    twice = fit(data.replace(noise=FrfNoise.independent(CH, f, 2 * C, np.inf, "given")),
                model=model)
    for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        assert lines.stderr[n] == pytest.approx(plain.stderr[n], rel=1e-9)
        assert double.stderr[n] == pytest.approx(twice.stderr[n], rel=1e-9)
        assert double.stderr[n] != pytest.approx(plain.stderr[n], rel=1e-3)

"""SteeringModel and SteeringParameters: tiers (a) by hand, (b) python-control, (d) properties."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.errors import ParameterError
from sysid.system.model import SteeringModel, channel_units, parse_channel
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import EPAS, FFB

ALL_CHANNELS = [f"G{i}{j}" for i in range(1, 5) for j in range(1, 4)]
GRID = np.logspace(-2, 2, 400)


@pytest.mark.parametrize("params", [EPAS, FFB], ids=["epas", "ffb"])
@pytest.mark.parametrize("J_arm", [0.0, 0.057])
def test_frequency_response_matches_python_control(params, J_arm):
    model = SteeringModel(params, J_arm=J_arm)
    ours = model.frequency_response(GRID, ALL_CHANNELS)
    ref = control.frequency_response(model.state_space(), 2 * np.pi * GRID).complex
    ref = np.stack([ref[int(ch[1]) - 1, int(ch[2]) - 1] for ch in ALL_CHANNELS])
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=0)


@pytest.mark.parametrize("params", [EPAS, FFB], ids=["epas", "ffb"])
def test_frequency_response_matches_extended_precision(params):
    """Against C (sI − A)⁻¹ B in 40-digit arithmetic (mpmath), with a rack stiffness.

    With c_p > 0, M_tb at low frequency is a small twist of two large angles:
    python-control's double-precision solve loses digits there (1.4e-9 relative
    for FFb at 0.01 Hz); the closed form keeps them.
    """
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    model = SteeringModel(params, J_arm=0.03, c_p=80.0)
    A, B, C, _ = (mp.matrix(m.tolist()) for m in model.matrices())
    grid = GRID[::40]
    ours = model.response_matrix(grid)
    for k, f in enumerate(grid):
        s = mp.mpc(0, 2 * mp.pi * mp.mpf(float(f)))
        exact = C * (s * mp.eye(4) - A) ** -1 * B
        ref = np.array([[complex(exact[i, j]) for j in range(3)] for i in range(4)])
        np.testing.assert_allclose(ours[:, :, k], ref, rtol=1e-12, atol=0)


def test_state_space_names():
    sys = SteeringModel(EPAS).state_space()
    assert sys.input_labels == ["M_arm", "M_d", "M_mot"]
    assert sys.output_labels == ["omega_s", "theta_p", "omega_p", "M_tb"]
    assert sys.nstates == 4


@pytest.mark.parametrize("p", [EPAS, FFB], ids=["epas", "ffb"])
def test_low_frequency_limits_by_hand(p):
    """Free wheel, no rack stiffness: at DC the two inertias turn together against b_s + b_p."""
    f = np.array([1e-7])
    G23, G33, G43 = SteeringModel(p).frequency_response(f)
    np.testing.assert_allclose(G33, p.i_mot / (p.b_s + p.b_p), rtol=1e-6)
    # the motor turns the pinion ahead of the wheel: the torsion-bar torque is negative
    np.testing.assert_allclose(G43, -p.i_mot * p.b_s / (p.b_s + p.b_p), rtol=1e-6)
    s = 2j * np.pi * f
    np.testing.assert_allclose(G23 * s, p.i_mot / (p.b_s + p.b_p), rtol=1e-6)


@pytest.mark.parametrize("p", [EPAS, FFB], ids=["epas", "ffb"])
def test_rack_stiffness_dc_gain_by_hand(p):
    c_p = 120.0
    (G23,) = SteeringModel(p, c_p=c_p).frequency_response([1e-8], ("G23",))
    np.testing.assert_allclose(G23.real, p.i_mot / c_p, rtol=1e-6)


@pytest.mark.parametrize("p", [EPAS, FFB], ids=["epas", "ffb"])
def test_high_frequency_inertia_line_by_hand(p):
    """Far above the torsion mode the motor only sees J_p: G33 → i_mot/(J_p s)."""
    f = np.array([1e5])
    s = 2j * np.pi * f
    (G33,) = SteeringModel(p).frequency_response(f, ("G33",))
    np.testing.assert_allclose(G33, p.i_mot / (p.J_p * s), rtol=1e-3)


param_values = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(b_s=param_values, J_s=param_values, c_tb=param_values, k_tb=param_values,
       b_p=param_values, J_p=param_values, i_mot=st.floats(0.5, 50.0),
       f=st.floats(1e-3, 1e3))
def test_reciprocity_and_derivative_relations(b_s, J_s, c_tb, k_tb, b_p, J_p, i_mot, f):
    """Maxwell–Betti: θs/M_mot = i_mot·θp/M_arm; ω = s·θ for every input."""
    p = SteeringParameters(b_s=b_s, J_s=J_s, c_tb=c_tb, k_tb=k_tb, b_p=b_p, J_p=J_p, i_mot=i_mot)
    H = SteeringModel(p).response_matrix([f])
    s = 2j * np.pi * f
    np.testing.assert_allclose(H[0, 2] / s, i_mot * H[1, 0], rtol=1e-8)
    np.testing.assert_allclose(H[2], s * H[1], rtol=1e-12)


def test_channel_parsing_and_units():
    assert parse_channel("G43") == (3, 2)
    assert channel_units("G43") == "N*m/(N*m)"
    assert channel_units("G33") == "(rad/s)/(N*m)"
    assert channel_units("G23") == "(rad)/(N*m)"
    for bad in ("G53", "G40", "X23", "G2"):
        with pytest.raises(ParameterError, match="channel"):
            parse_channel(bad)


@pytest.mark.parametrize("grid", [[0.0, 1.0], [-1.0], [np.nan], []])
def test_bad_frequency_grid(grid):
    with pytest.raises(ParameterError, match="freq_hz"):
        SteeringModel(EPAS).frequency_response(grid)


@pytest.mark.parametrize("field", SteeringParameters.names())
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, "abc"])
def test_parameters_validated(field, value):
    with pytest.raises(ParameterError, match=field):
        EPAS.replace(**{field: value})


def test_parameters_dict_round_trip_and_errors():
    assert SteeringParameters.from_dict(EPAS.as_dict()) == EPAS
    with pytest.raises(ParameterError, match="missing"):
        SteeringParameters.from_dict({"b_s": 1.0})
    with pytest.raises(ParameterError, match="unknown"):
        SteeringParameters.from_dict({**EPAS.as_dict(), "c_p": 1.0})
    assert SteeringParameters.unit("J_s") == "kg*m^2"


def test_model_arguments_validated():
    with pytest.raises(ParameterError, match="J_arm"):
        SteeringModel(EPAS, J_arm=-0.1)
    with pytest.raises(ParameterError, match="params"):
        SteeringModel({"J_s": 1.0})

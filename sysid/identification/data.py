"""Measured frequency responses prepared for the fit: one :class:`FitData` per log.

A :class:`FitData` holds, per channel (``"G33"``, or a user model's channel
name), the frequency grid, the complex response, and — when the estimator gave
them — the coherence and the variance of the complex estimate. It is built from
a log by the estimation stage (:func:`sysid.estimate`), from an ``frf.FRF``
(:meth:`FitData.from_frf`), from plain arrays (:meth:`FitData.from_arrays`), or
by the closed-loop routes of :mod:`sysid.identification.routes`. It is the one
container of measured data the fitter takes; FRFs themselves are ``frf.FRF``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.errors import FitError
from sysid.frozen import read_only
from sysid.identification.greybox import Sampling
from sysid.system.model import INPUTS, OUTPUTS

__all__ = ["ChannelData", "FitData", "FrfNoise", "SweepKernel", "steering_channel"]


@dataclass(frozen=True)
class SweepKernel:
    """How each point of a sweep estimate is formed from the record's DFT.

    Point m of the estimate is ``Σ_o weight[m, o] · correction[m, o] · Y(z_o)/U(z_o)`` over
    the DFT bins ``z_o = exp(j2π nodes_hz[m, o]/fs)`` of the record extended with zeros
    (``frf.sweep_response(..., extend="zero")``; ``correction`` is the estimate's own
    factor, e.g. the hold correction). A model is seen through it exactly: its
    response averaged over the nodes with these weights. And a log whose plant does
    not rest at the record's ends (a rack load keeps an EPAS moving) has, beside
    ``G·U``, the transient ``Φ(z)·(v₀ + z⁻ᴺ v₁) + c·S(z)`` in its DFT:
    ``Φ(z) = C (zI − A_d)⁻¹ z`` the plant's free response, ``v₀``, ``v₁`` real state
    vectors (the states at the record's ends), ``S(z) = (1 − z⁻ᴺ)/(1 − z⁻¹)`` a step
    over the record and ``c`` the output's level — the transient term of Pintelon,
    Schoukens & Vandersteen (IEEE Trans. Autom. Control 42(12), 1997) for the DFT
    of a finite record. The estimate sees it as ``Σ_o coef · (…)(z_o)``
    (:attr:`coef`); the fit solves for ``v₀``, ``v₁``, ``c`` beside the parameters
    (:mod:`sysid.identification.fitter`).

    Parameters
    ----------
    nodes_hz : ndarray (n, n_taps)
        Frequencies of the DFT bins each point averages, Hz.
    weight : ndarray (n, n_taps)
        The kernel's weights (each row sums to 1).
    input_dft : ndarray (n, n_taps), complex
        The input's DFT at the nodes.
    correction : ndarray (n, n_taps), complex
        The estimate's own factor at each node (ones if none).
    record_samples : int
        N, the record's length before the zeros.
    fs : float
        Sampling rate, Hz.
    alias_gain : ndarray (n,), complex, optional
        How the plant's aliasing (the zero-order-hold sum beyond its first term,
        :meth:`~sysid.identification.greybox.Sampling.alias_tail`) enters the
        corrected estimate: the kernel's average of ``(1 + H_d)·κ`` with a logged rack torque
        (:func:`sysid.estimation.hold_correction`; the rack torque acts continuously,
        so only the motor torque's part aliases), ones otherwise.
    """

    nodes_hz: np.ndarray
    weight: np.ndarray
    input_dft: np.ndarray
    correction: np.ndarray
    record_samples: int
    fs: float
    alias_gain: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = np.asarray(self.nodes_hz, dtype=float)
        w = np.asarray(self.weight, dtype=float)
        U = np.asarray(self.input_dft, dtype=complex)
        c = np.asarray(self.correction, dtype=complex)
        if f.ndim != 2 or any(a.shape != f.shape for a in (w, U, c)):
            raise FitError(f"sweep kernel: nodes_hz {f.shape}, weight {w.shape}, input_dft "
                           f"{U.shape} and correction {c.shape} must be one (n, n_taps) shape")
        if not (int(self.record_samples) > 0 and float(self.fs) > 0):
            raise FitError(f"sweep kernel: expected record_samples > 0 and fs > 0, got "
                           f"{self.record_samples}, {self.fs}")
        g = np.ones(f.shape[:1], dtype=complex) if self.alias_gain is None else \
            np.asarray(self.alias_gain, dtype=complex).ravel()
        if g.shape != f.shape[:1]:
            raise FitError(f"sweep kernel: alias_gain {g.shape}, expected {f.shape[:1]}")
        for name, v in (("nodes_hz", f), ("weight", w), ("input_dft", U), ("correction", c),
                        ("alias_gain", g)):
            object.__setattr__(self, name, read_only(v))
        object.__setattr__(self, "record_samples", int(self.record_samples))
        object.__setattr__(self, "fs", float(self.fs))

    def __len__(self) -> int:
        return self.nodes_hz.shape[0]

    def mask(self, keep: np.ndarray) -> SweepKernel:
        """The kernel of the points where ``keep`` (bool, or indices) holds."""
        return SweepKernel(self.nodes_hz[keep], self.weight[keep], self.input_dft[keep],
                           self.correction[keep], self.record_samples, self.fs,
                           self.alias_gain[keep])

    @property
    def coef(self) -> np.ndarray:
        """``correction · weight / U`` at the nodes: a term T(z) of the DFT adds Σ_o coef·T(z_o)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            c = self.correction * self.weight / self.input_dft
        return np.where(np.isfinite(c), c, 0.0)

    def step(self) -> np.ndarray:
        """``Σ_o coef · S(z_o)``: how an output's level enters each point (n,)."""
        zi = np.exp(-2j * np.pi * self.nodes_hz / self.fs)
        with np.errstate(divide="ignore", invalid="ignore"):
            S = (1.0 - zi ** self.record_samples) / (1.0 - zi)
        S = np.where(np.isfinite(S), S, float(self.record_samples))  # z = 1: N
        return np.sum(self.coef * S, axis=-1)


@dataclass(frozen=True, eq=False)
class FrfNoise:
    """The noise of an FRF estimate, as the fit needs it for its covariance and its χ² test.

    Each point p of the channels is, to first order in the noise,
    Ĝ_p = M_p Σ_j a_p(j) V(l_p + j), j = 0 … W − 1: a linear combination (the
    estimator's *influence* a_p) of the output noise V on W consecutive lines from
    ``first_line`` l_p, mixed into the channels by M_p (the identity; the hold
    correction's κ_p; the Jacobian of the indirect route's G = T/(C_r − C_y T)).
    V is independent across lines, with the covariance Σ_V of the point's lines
    (``source_cov``, taken constant across its window). Hence

        Cov(Ĝ_p, Ĝ_p') = M_p Σ_V M_p'ᴴ · Σ_j a_p(j) conj(a_p'(j + l_p − l_p')),

    non-zero where the windows overlap. The local polynomial estimate
    (``frf.lpm``): W = 2n + 1 DFT lines around each line; the record's response
    of the sweep estimator: the kernel's fine bins, a = weight·κ/U, carried onto
    the record's own (independent) DFT lines through the zero extension's Dirichlet
    kernel (W = 81 lines); a periodic
    or stepped-sine estimate: one independent "line" per point, a = 1 and Σ_V the
    point's own covariance.

    Attributes
    ----------
    channels : tuple of str
        The channels (rows of ``mixing``).
    freq_hz : ndarray, shape (n_p,)
    first_line : ndarray of int, shape (n_p,)
    influence : ndarray, shape (n_p, W), complex
    mixing : ndarray, shape (n_p, n_channels, n_sources), complex
    source_cov : ndarray, shape (n_sources, n_sources, n_p), complex
    dof : ndarray, shape (n_p,)
        Degrees of freedom of ``source_cov`` (inf: known).
    estimator : str
        What made the estimate ("lpm", "sweep", "periodic", "stepped", ...).
    line_cov : ndarray, shape (n_sources, n_sources, n_lines), complex, or None
        Σ_V line by line, lines ``line_first`` … (None: Σ_V constant across each point's
        window, ``source_cov``). A closed loop's output noise V = (I + G C_y)⁻¹ n turns
        its direction across a window where the loop gain changes fast.
    line_first : int
        The first line of ``line_cov``.
    """

    channels: tuple[str, ...]
    freq_hz: np.ndarray
    first_line: np.ndarray
    influence: np.ndarray
    mixing: np.ndarray
    source_cov: np.ndarray
    dof: np.ndarray
    estimator: str = "lpm"
    line_cov: np.ndarray | None = None
    line_first: int = 0

    def __post_init__(self) -> None:
        n_p = np.asarray(self.freq_hz).size
        shapes = {"first_line": (n_p,), "influence": (n_p, None),
                  "mixing": (n_p, len(self.channels), None), "dof": (n_p,)}
        for name, want in shapes.items():
            got = np.shape(getattr(self, name))
            if len(got) != len(want) or any(w is not None and g != w
                                            for g, w in zip(got, want, strict=True)):
                raise FitError(f"FrfNoise: {name}: expected shape {want}, got {got}")
        n_src = np.shape(self.mixing)[2]
        if np.shape(self.source_cov) != (n_src, n_src, n_p):
            raise FitError(f"FrfNoise: source_cov: expected {(n_src, n_src, n_p)}, got "
                           f"{np.shape(self.source_cov)}")
        if self.line_cov is not None:
            lc = np.shape(self.line_cov)
            last = int(np.max(self.first_line)) + np.shape(self.influence)[1] if n_p else 0
            if (len(lc) != 3 or lc[:2] != (n_src, n_src)
                    or (n_p and (int(np.min(self.first_line)) < self.line_first
                                 or last > self.line_first + lc[2]))):
                raise FitError(f"FrfNoise: line_cov: expected ({n_src}, {n_src}, lines) "
                               f"covering every window from line {self.line_first}, got {lc}")
            # contiguous, as it arrives in another process (pickle copies): numpy's sums
            # over a strided view group their terms otherwise, and the covariance moved by
            # 1e-12 between a serial run and the workers'
            object.__setattr__(self, "line_cov",
                               read_only(np.ascontiguousarray(self.line_cov)))
        object.__setattr__(self, "channels", tuple(self.channels))
        for name in ("freq_hz", "first_line", "influence", "mixing", "source_cov", "dof"):
            object.__setattr__(self, name, read_only(np.asarray(getattr(self, name))))

    @classmethod
    def independent(cls, channels: Sequence[str], freq_hz: Any, covariance: Any, dof: Any,
                    estimator: str) -> FrfNoise:
        """Independent points with their own covariance (n_ch, n_ch, n_p): periodic, stepped."""
        f = np.asarray(freq_hz, dtype=float)
        C = np.asarray(covariance, dtype=complex)
        k = len(channels)
        return cls(tuple(channels), f, np.arange(f.size), np.ones((f.size, 1), dtype=complex),
                   np.broadcast_to(np.eye(k, dtype=complex), (f.size, k, k)).copy(), C,
                   np.broadcast_to(np.asarray(dof, dtype=float), f.shape).copy(), estimator)

    def covariance(self) -> np.ndarray:
        """Cov(Ĝ_p) across the channels at each point, shape (n_channels, n_channels, n_p).

        With ``line_cov``: M_p (Σ_j |a_p(j)|² Σ_V(l_p + j)) M_pᴴ.
        """
        if self.line_cov is None:
            gain = np.sum(np.abs(self.influence) ** 2, axis=1)
            S = np.moveaxis(self.source_cov, 2, 0) * gain[:, None, None]  # (n_p, s, s)
        else:
            at = self.first_line[:, None] - self.line_first + np.arange(self.influence.shape[1])
            S = np.einsum("pj,stpj->pst", np.abs(self.influence) ** 2, self.line_cov[..., at])
        C = self.mixing @ S @ np.conj(self.mixing).transpose(0, 2, 1)
        return np.moveaxis(C, 0, 2)

    def with_mixing(self, mixing: np.ndarray, channels: Sequence[str] | None = None
                    ) -> FrfNoise:
        """The same noise through other channels: ``mixing`` (n_p, n_new, n_channels) applied."""
        M = np.asarray(mixing) @ self.mixing
        return dataclasses.replace(self, mixing=M, channels=tuple(channels or self.channels))

    def mask(self, keep: np.ndarray) -> FrfNoise:
        """The points where ``keep`` holds."""
        return dataclasses.replace(
            self, freq_hz=self.freq_hz[keep], first_line=self.first_line[keep],
            influence=self.influence[keep], mixing=self.mixing[keep],
            source_cov=self.source_cov[..., keep], dof=self.dof[keep])

    def at(self, freq_hz: Any, channels: Sequence[str] | None = None) -> FrfNoise:
        """The noise at these points (a subset of ``freq_hz``), channels renamed if given.

        Raises
        ------
        FitError
            A frequency is not one of the noise model's points.
        """
        out = self.mask(self.positions(freq_hz))
        return out if channels is None else dataclasses.replace(out, channels=tuple(channels))

    def positions(self, freq_hz: Any) -> np.ndarray:
        """The index of each of these frequencies among the noise model's points.

        Raises
        ------
        FitError
            A frequency is not one of the noise model's points.
        """
        f = np.asarray(freq_hz, dtype=float)
        pos = np.clip(np.searchsorted(self.freq_hz, f), 0, max(self.freq_hz.size - 1, 0))
        if f.size and (self.freq_hz.size == 0
                       or not np.allclose(self.freq_hz[pos], f, rtol=1e-12, atol=0.0)):
            raise FitError("FrfNoise: the data's frequencies are not the noise model's points")
        return pos


@dataclass(frozen=True)
class ChannelData:
    """One measured channel: ``freq_hz`` (n,), complex ``response`` (n,), optional extras.

    ``variance`` is E|Ĥ − H|² of the complex estimate (inf where uninformative);
    ``coherence`` the magnitude-squared coherence behind it; ``kernel`` how a sweep
    estimate formed it from the record (:class:`SweepKernel`: the model seen exactly
    through it, and the record's transient fitted).
    """

    channel: str
    freq_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray | None = None
    variance: np.ndarray | None = None
    kernel: SweepKernel | None = None

    def __post_init__(self) -> None:
        f = np.asarray(self.freq_hz, dtype=float).ravel()
        H = np.asarray(self.response, dtype=complex).ravel()
        if f.shape != H.shape:
            raise FitError(f"{self.channel}: freq_hz {f.shape} and response {H.shape} differ")
        for name in ("coherence", "variance"):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=float).ravel()
                if v.shape != f.shape:
                    raise FitError(f"{self.channel}: {name} shape {v.shape} != {f.shape}")
                object.__setattr__(self, name, read_only(v))
        if self.kernel is not None and len(self.kernel) != f.size:
            raise FitError(f"{self.channel}: a sweep kernel of {len(self.kernel)} points, the "
                           f"channel has {f.size}")
        object.__setattr__(self, "freq_hz", read_only(f))
        object.__setattr__(self, "response", read_only(H))

    def mask(self, keep: np.ndarray) -> ChannelData:
        """The channel at the points where ``keep`` (bool, or indices) holds."""
        return ChannelData(
            self.channel, self.freq_hz[keep], self.response[keep],
            None if self.coherence is None else self.coherence[keep],
            None if self.variance is None else self.variance[keep],
            None if self.kernel is None else self.kernel.mask(keep),
        )


def steering_channel(output: str, input: str) -> str | None:
    """``("omega_p", "M_mot")`` -> ``"G33"``; None if the names are not the model's."""
    if output in OUTPUTS and input in INPUTS:
        return f"G{OUTPUTS.index(output) + 1}{INPUTS.index(input) + 1}"
    return None


@dataclass(frozen=True)
class FitData:
    """Measured FRFs of one log, by channel, with how they were obtained.

    Parameters
    ----------
    channel_data : tuple of ChannelData
    source : str
        File or label, for reports.
    method : str
        ``"open_loop"``, ``"indirect"`` (closed loop, known controller taken out),
        ``"closed_loop"`` (closed-loop responses, for the direct fit) or ``"given"``.
    sampling : Sampling or None
        Sampling effects the model should include for these data (from the log).
    excited_band_hz : (float, float) or None
        The excitation band, when known; the fit's default band.
    info : mapping
        JSON-safe notes (system, i_mot, estimator settings, controller spec, ...);
        read-only.
    closed : FitData or None
        For indirect data (method ``"indirect"``): the measured closed-loop responses
        y/θp,ref they were computed from (the direct route fits these).
    controller : Controller or None
        The controller in the loop of closed-loop data (``info["controller"]`` is its
        spec, ``info["controller_discretization"]`` how it ran).
    noise : FrfNoise or None
        The estimator's noise model (local-polynomial estimates): the fit's error bars
        and its lack-of-fit test come from it.

    Examples
    --------
    >>> d = FitData.from_arrays([1.0, 2.0], {"G33": [1 + 1j, 2 + 0j]})
    >>> d.channels, d.response("G33").shape
    (('G33',), (2,))
    """

    channel_data: tuple[ChannelData, ...]
    source: str = "<data>"
    method: str = "given"
    sampling: Sampling | None = None
    excited_band_hz: tuple[float, float] | None = None
    info: Mapping[str, Any] = field(default_factory=dict)
    closed: FitData | None = field(default=None, repr=False)
    controller: Any = field(default=None, repr=False)
    noise: FrfNoise | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        names = [c.channel for c in self.channel_data]
        if not names:
            raise FitError(f"{self.source}: no measured channels")
        if len(set(names)) != len(names):
            raise FitError(f"{self.source}: duplicate channels {names}")
        if self.closed is not None and not isinstance(self.closed, FitData):
            raise FitError(f"{self.source}: closed: expected FitData, got "
                           f"{type(self.closed).__name__}")
        object.__setattr__(self, "channel_data", tuple(self.channel_data))
        object.__setattr__(self, "info", read_only(dict(self.info)))

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(c.channel for c in self.channel_data)

    @property
    def system(self) -> str | None:
        """``"epas"`` or ``"ffb"`` when known (``info["system"]``)."""
        return self.info.get("system")

    def get(self, channel: str) -> ChannelData:
        for c in self.channel_data:
            if c.channel == channel:
                return c
        raise FitError(f"{self.source}: channel {channel!r} not measured; has {self.channels}")

    def freq_hz(self, channel: str) -> np.ndarray:
        return self.get(channel).freq_hz

    def response(self, channel: str) -> np.ndarray:
        return self.get(channel).response

    def subset(self, channels: Sequence[str]) -> FitData:
        """These data with only ``channels``."""
        return self.replace(channel_data=tuple(self.get(c) for c in channels))

    def select(self, f_min: float, f_max: float) -> FitData:
        """Keep the points with f_min <= f <= f_max (Hz)."""
        return self.replace(channel_data=tuple(
            c.mask((c.freq_hz >= f_min) & (c.freq_hz <= f_max)) for c in self.channel_data))

    def replace(self, **changes: Any) -> FitData:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # -- builders ------------------------------------------------------------------------------
    @classmethod
    def from_arrays(
        cls,
        freq_hz: Any,
        responses: Mapping[str, Any],
        *,
        coherence: Mapping[str, Any] | None = None,
        variance: Mapping[str, Any] | None = None,
        **kwargs: Any,
    ) -> FitData:
        """From one grid and ``{channel: complex response}`` (optional coherence/variance maps)."""
        f = np.asarray(freq_hz, dtype=float)
        chans = tuple(
            ChannelData(ch, f, H, None if coherence is None else coherence.get(ch),
                        None if variance is None else variance.get(ch))
            for ch, H in responses.items()
        )
        return cls(chans, **kwargs)

    @classmethod
    def from_frf(
        cls,
        frf_obj: Any,
        channel_map: Mapping[tuple[str, str], str] | None = None,
        *,
        common_grid: bool = False,
        kernel: SweepKernel | None = None,
        **kwargs: Any,
    ) -> FitData:
        """From an ``frf.FRF``: each (output, input) pair becomes a channel.

        Steering signal names map to ``G_ij`` (``omega_p`` per ``M_mot`` -> ``"G33"``);
        other names give the channel ``output`` (single input) or ``output/input``,
        unless ``channel_map`` names them. Bins with a NaN response or infinite
        variance are left out — per channel, or, with ``common_grid``, wherever any
        channel has one (one grid for every channel, as the indirect route needs).
        ``FRF.excited`` gives the default band. ``kernel`` (on the FRF's grid) goes
        with every channel. Further keywords are fields of :class:`FitData`.
        """
        f = np.asarray(frf_obj.freq_hz, dtype=float)
        R = np.asarray(frf_obj.response)
        coh = getattr(frf_obj, "coherence", None)
        var = getattr(frf_obj, "response_variance", None)
        common = f > 0
        if common_grid:
            common = common & np.all(np.isfinite(R), axis=(0, 1))
            if var is not None:
                common = common & np.all(np.isfinite(np.asarray(var)), axis=(0, 1))
        outs = tuple(getattr(frf_obj, "output_names", None) or
                     [f"y{i}" for i in range(R.shape[0])])
        ins = tuple(getattr(frf_obj, "input_names", None) or [f"u{j}" for j in range(R.shape[1])])
        chans = []
        for i, o in enumerate(outs):
            for j, u in enumerate(ins):
                name = None
                if channel_map is not None:
                    name = channel_map.get((o, u))
                    if name is None:
                        continue
                name = name or steering_channel(o, u) or (o if len(ins) == 1 else f"{o}/{u}")
                H = R[i, j]
                c = None if coh is None else np.asarray(coh)[i, j]
                v = None if var is None else np.asarray(var)[i, j]
                keep = common & np.isfinite(H)
                if v is not None:
                    keep &= np.isfinite(v)
                chd = ChannelData(name, f, H, c, v, kernel)
                chans.append(chd.mask(keep))
        excited = getattr(frf_obj, "excited", None)
        if excited is not None and "excited_band_hz" not in kwargs:
            ex = np.asarray(excited, dtype=bool)
            if ex.any():
                kwargs["excited_band_hz"] = (float(f[ex].min()), float(f[ex].max()))
        kwargs.setdefault("info", {"estimator": getattr(frf_obj, "estimator", None),
                                   "settings": dict(getattr(frf_obj, "settings", {}) or {})})
        return cls(tuple(chans), **kwargs)


def as_fit_data(data: Any) -> list[FitData]:
    """Normalize the measured data :func:`sysid.fit` accepts into a list of :class:`FitData`.

    Recordings are the fitter's to estimate (:func:`sysid.estimate`); here: FitData,
    an ``frf.FRF``, ``{channel: (freq_hz, response)}`` or a list of them.
    """
    if isinstance(data, FitData):
        return [data]
    if hasattr(data, "response") and hasattr(data, "freq_hz"):
        return [FitData.from_frf(data)]
    if isinstance(data, Mapping):
        # {channel: (freq, H)}
        chans = []
        for ch, val in data.items():
            try:
                f, H = val
            except (TypeError, ValueError):
                raise FitError(
                    f"data[{ch!r}]: expected a (freq_hz, response) pair, got {type(val).__name__}"
                ) from None
            chans.append(ChannelData(str(ch), f, H))
        return [FitData(tuple(chans))]
    if isinstance(data, Sequence) and not isinstance(data, str | bytes):
        out: list[FitData] = []
        for d in data:
            out.extend(as_fit_data(d))
        if not out:
            raise FitError("data: an empty list of measurements")
        return out
    raise FitError(
        "data: expected FitData, an frf.FRF, a {channel: (freq_hz, response)} mapping or a list "
        f"of them, got {type(data).__name__}"
    )

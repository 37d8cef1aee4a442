"""Signal maps: which source in a file becomes which canonical signal (docs/signal-maps.md).

A map is a dict (or a TOML file of the same shape)::

    M_mot   = "/steering:M_mot"                           # MCAP "<topic>:<field path>"
    theta_p = {source = "/joint_states:position[0]", scale = 0.0625}   # SI = scale*raw + offset
    omega_p = "omega_mx"                                  # a column / .mat variable
    time    = "t"                                         # optional: time column / variable
    fs      = 2500.0                                      # optional: rate for files without time

``fs`` may also name a scalar variable of the file (e.g. ``fs = "Fs"``).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sysid.errors import SignalMapError
from sysid.io.messages import plain
from sysid.recording import CANONICAL_UNITS

__all__ = [
    "DEFAULT_MCAP_CANDIDATES",
    "FieldPath",
    "SignalMap",
    "SignalSpec",
    "parse_field_path",
    "parse_signal_map",
]

#: Canonical signals the project's own logs may hold, in column order.
PROJECT_SIGNALS = ("M_mot", "theta_p", "omega_p", "M_tb", "omega_s", "M_d", "theta_p_ref",
                   "theta_s", "M_arm", "M_tb_ref")

FieldPath = tuple[str | int, ...]
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_TOKEN = re.compile(r"\s*(?:([A-Za-z_][A-Za-z0-9_\- ]*)|\[(\d+)\])")


def parse_field_path(text: str) -> FieldPath:
    """Parse ``"a.b[2].c"`` into ``("a", "b", 2, "c")``.

    >>> parse_field_path("position[0]")
    ('position', 0)
    >>> parse_field_path("header.stamp.sec")
    ('header', 'stamp', 'sec')
    """
    if not isinstance(text, str) or not text.strip():
        raise SignalMapError(f"empty field path {text!r}")
    out: list[str | int] = []
    pos = 0
    text = text.strip()
    while pos < len(text):
        if text[pos] == "." and out and isinstance(out[-1], str | int):
            pos += 1
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise SignalMapError(
                f"bad field path {text!r} at position {pos}: expected a name or [index]")
        out.append(m.group(1).strip() if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return tuple(out)


def format_field_path(path: FieldPath) -> str:
    """Inverse of :func:`parse_field_path`."""
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else p)
    return s


@dataclass(frozen=True)
class SignalSpec:
    """Where one signal comes from: ``value_SI = scale * raw + offset``.

    Attributes
    ----------
    name : str
        Canonical signal name.
    source : str
        ``"<topic>:<field path>"`` for MCAP, a column or variable (with ``[i]``) otherwise.
    scale, offset : float
    unit : str or None
        Unit after scaling; the canonical SI unit when None.
    """

    name: str
    source: str
    scale: float = 1.0
    offset: float = 0.0
    unit: str | None = None

    def _mcap_parts(self) -> tuple[str, str]:
        """(topic, field path text) of an MCAP source ``"<topic>:<field path>"``."""
        topic, sep, path = self.source.rpartition(":")
        if not sep:
            raise SignalMapError(
                f"signal {self.name!r}: MCAP source {self.source!r} must be "
                f"'<topic>:<field path>'")
        return topic, path

    @property
    def topic(self) -> str:
        """MCAP topic (the part before the last ``:``)."""
        return self._mcap_parts()[0]

    @property
    def field(self) -> FieldPath:
        """Field path inside an MCAP message."""
        return parse_field_path(self._mcap_parts()[1])

    def apply(self, raw):
        """Return ``scale * raw + offset`` (no arithmetic at all for the identity)."""
        if self.scale == 1.0 and self.offset == 0.0:
            return raw
        return raw * self.scale + self.offset


@dataclass(frozen=True)
class SignalMap:
    """A parsed signal map.

    Attributes
    ----------
    specs : tuple of SignalSpec
        Required signals (a missing one is an error), in column order.
    time : str or None
        Time column / variable (tables, .mat) or an MCAP time source
        (``log_time``, ``publish_time``, ``header``).
    time_scale : float
        Seconds per unit of the time source (1.0: seconds; 1e-9 for nanoseconds).
    fs : float or str or None
        Sample rate in Hz, or the name of a scalar variable holding it.
    is_default : bool
        True for the built-in map: absent signals are skipped, not errors.
    """

    specs: tuple[SignalSpec, ...]
    time: str | None = None
    time_scale: float | None = None
    fs: float | str | None = None
    is_default: bool = False
    candidates: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs)

    def __getitem__(self, name: str) -> SignalSpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise KeyError(name)


def _finite(value: Any, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SignalMapError(f"{what}: expected a number, got {plain(value)}") from None
    if not math.isfinite(v):
        raise SignalMapError(f"{what}: expected a finite number, got {plain(value)}")
    return v


def _spec(name: str, entry: Any, origin: str) -> SignalSpec:
    if not _NAME.match(name):
        raise SignalMapError(f"{origin}: signal name {name!r} is not an identifier")
    if isinstance(entry, str):
        if not entry.strip():
            raise SignalMapError(f"{origin}: signal {name!r} has an empty source")
        return SignalSpec(name, entry.strip())
    if isinstance(entry, Mapping):
        unknown = set(entry) - {"source", "scale", "offset", "unit"}
        if unknown:
            raise SignalMapError(
                f"{origin}: signal {name!r} has unknown keys {sorted(unknown)}; "
                f"expected source, scale, offset, unit")
        src = entry.get("source")
        if not isinstance(src, str) or not src.strip():
            raise SignalMapError(f"{origin}: signal {name!r} needs a 'source' string")
        unit = entry.get("unit")
        if unit is not None and not isinstance(unit, str):
            raise SignalMapError(f"{origin}: signal {name!r}: unit must be a string")
        scale = _finite(entry.get("scale", 1.0), f"{origin}: {name}.scale")
        if scale == 0.0:
            raise SignalMapError(f"{origin}: {name}.scale must not be 0")
        return SignalSpec(name, src.strip(), scale,
                          _finite(entry.get("offset", 0.0), f"{origin}: {name}.offset"), unit)
    raise SignalMapError(
        f"{origin}: signal {name!r}: expected a source string or a table "
        f"{{source, scale, offset}}, got {type(entry).__name__}")


def parse_signal_map(signals: Any) -> SignalMap:
    """Parse a signal map given as a dict, a TOML path, a list of names, or None.

    Parameters
    ----------
    signals : dict, str, os.PathLike, sequence of str or None
        None selects the default map (the project's own layouts, absent signals skipped);
        a sequence of canonical names selects those from the default map, all required.

    Returns
    -------
    SignalMap

    Raises
    ------
    SignalMapError
        Malformed map, naming the entry and what was expected.

    Examples
    --------
    >>> m = parse_signal_map({"theta_p": {"source": "theta_mx", "scale": 0.5}, "fs": 2500})
    >>> m["theta_p"].scale, m.fs
    (0.5, 2500.0)
    """
    if signals is None:
        return default_map()
    if isinstance(signals, SignalMap):
        return signals
    origin = "signal map"
    if isinstance(signals, str | os.PathLike) and not isinstance(signals, Mapping):
        path = Path(signals)
        origin = str(path)
        try:
            signals = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SignalMapError(f"signal map file {path} does not exist") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
            raise SignalMapError(f"{path}: not a valid TOML signal map ({exc})") from None
    elif isinstance(signals, Sequence) and not isinstance(signals, bytes | bytearray):
        names = list(signals)
        bad = [n for n in names if n not in PROJECT_SIGNALS]
        if bad or not names:
            raise SignalMapError(
                f"unknown signal names {bad} (or none given); the default map has "
                f"{list(PROJECT_SIGNALS)}; pass a dict to map other sources")
        base = default_map()
        return SignalMap(tuple(s for s in base.specs if s.name in names), is_default=True,
                         candidates={n: base.candidates[n] for n in names}, time=base.time)
    if not isinstance(signals, Mapping):
        raise SignalMapError(
            f"signal map must be a dict, a TOML path or a list of names, got "
            f"{type(signals).__name__}")
    specs = []
    time = None
    time_scale = None
    fs: float | str | None = None
    for key, entry in signals.items():
        if key == "time":
            if isinstance(entry, Mapping):
                unknown = set(entry) - {"source", "scale"}
                if unknown or not isinstance(entry.get("source"), str):
                    raise SignalMapError(
                        f"{origin}: time must be a source string or {{source, scale}}")
                time = entry["source"]
                time_scale = _finite(entry.get("scale", 1.0), f"{origin}: time.scale")
            elif isinstance(entry, str) and entry.strip():
                time = entry.strip()
            else:
                raise SignalMapError(f"{origin}: time must be a source string, got {plain(entry)}")
        elif key == "fs":
            if isinstance(entry, str):
                fs = entry
            else:
                fs = _finite(entry, f"{origin}: fs")
                if fs <= 0:
                    raise SignalMapError(f"{origin}: fs must be positive, got {plain(entry)}")
        else:
            specs.append(_spec(str(key), entry, origin))
    if not specs:
        raise SignalMapError(f"{origin}: maps no signal")
    if time is not None and fs is not None:
        raise SignalMapError(f"{origin}: give either time or fs, not both")
    return SignalMap(tuple(specs), time=time, time_scale=time_scale, fs=fs)


#: MCAP sources tried, in order, for each signal by the default map: layouts (a) bundled JSON,
#: (b) per-topic JSON, (c) per-topic ROS 2 std_msgs/msg/Float64.
DEFAULT_MCAP_CANDIDATES: Mapping[str, tuple[str, ...]] = {
    name: (f"/steering:{name}", f"/steering/{name}:value", f"/steering/{name}:data")
    for name in PROJECT_SIGNALS
}


def default_map() -> SignalMap:
    """The built-in map: canonical names as MCAP topics/fields, columns or variables."""
    specs = tuple(SignalSpec(n, n) for n in PROJECT_SIGNALS)
    return SignalMap(specs, is_default=True, candidates=dict(DEFAULT_MCAP_CANDIDATES))


def unit_of(spec: SignalSpec) -> str:
    """Unit of a mapped signal: the map's, else the canonical SI unit, else ''."""
    if spec.unit is not None:
        return spec.unit
    return CANONICAL_UNITS.get(spec.name, "")

"""A drafted signal map for a log the project did not write (``sysid map``).

:func:`draft_signal_map` lists a file's sources (:mod:`sysid.io.map_sources`), reads each
name as words — CamelCase, snake_case, brackets and unit suffixes split:
``PinionAngle_deg`` is *pinion angle* in *deg*, ``pinion_speed[deg/s]`` *pinion speed* in
*deg/s*, ``MotTrq_Nm`` *motor torque* in *Nm* — and matches them, with synonyms, to the
canonical signals of the paper's plant model (section II-A, eq. (1)-(2): u = M_mot,
y = [ωs, θp, ωp, M_tb], d = [M_arm, M_d]).  The unit becomes the entry's ``scale``
(value_SI = scale · raw + offset, docs/signal-maps.md); every guess carries its reason,
which :meth:`MapDraft.to_toml` writes as a comment.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from sysid.errors import LogFormatError, SignalMapError
from sysid.io.map_sources import LogSource, list_sources
from sysid.io.raw import DEFAULT_TIME_NAMES, default_time_scale

__all__ = ["MapDraft", "SignalGuess", "draft_signal_map", "read_name"]

#: Canonical signals a draft looks for, in the order a map lists them.
SIGNALS = ("M_mot", "theta_p", "omega_p", "M_tb", "theta_p_ref", "omega_s", "theta_s",
           "M_d", "M_arm", "M_tb_ref")
#: Outputs of the fitted channels G23, G33, G43; a fit needs one of them and an input:
#: M_mot, or the reference theta_p_ref of a closed loop (the reference method).
FIT_OUTPUTS = ("theta_p", "omega_p", "M_tb")

_PI = math.pi
#: Unit spellings (lower case, after :func:`_unit_key`) -> (dimension, factor to SI, SI unit).
UNITS: Mapping[str, tuple[str, float, str]] = {
    **{u: ("angle", _PI / 180.0, "rad") for u in ("deg", "degree", "degrees", "°")},
    "rad": ("angle", 1.0, "rad"), "mrad": ("angle", 1e-3, "rad"),
    **{u: ("speed", _PI / 180.0, "rad/s") for u in ("deg/s", "dps", "degps", "°/s",
                                                    "degpersec", "deg/sec")},
    **{u: ("speed", 1.0, "rad/s") for u in ("rad/s", "radps", "rad/sec", "rps_rad")},
    **{u: ("speed", 2.0 * _PI / 60.0, "rad/s") for u in ("rpm", "rev/min", "u/min", "1/min")},
    **{u: ("torque", 1.0, "N·m") for u in ("nm", "n·m", "n*m", "n.m", "n m", "n-m")},
    **{u: ("torque", 1e-3, "N·m") for u in ("mnm", "mn·m", "mn*m", "mn.m", "nmm", "n·mm")},
    **{u: ("torque", 1e-2, "N·m") for u in ("cnm", "cn·m", "ncm", "n·cm")},
    **{u: ("torque", 1e3, "N·m") for u in ("knm", "kn·m", "kn*m")},
    "n": ("force", 1.0, "N"), "kn": ("force", 1e3, "N"),
    **{u: ("time", 1.0, "s") for u in ("s", "sec", "second", "seconds")},
    "ms": ("time", 1e-3, "s"), "us": ("time", 1e-6, "s"), "µs": ("time", 1e-6, "s"),
    "ns": ("time", 1e-9, "s"),
    **{u: ("other", 1.0, u) for u in ("v", "a", "%", "m", "m/s", "m/s^2", "m/s2", "g", "hz",
                                      "w", "bar", "degc", "°c", "k", "ma", "mv", "kw")},
}

#: Words (lower case) that name a quantity, a place in the steering system, or a reference.
QUANTITY_WORDS: Mapping[str, str] = {
    **dict.fromkeys(("angle", "ang", "agl", "pos", "position", "theta", "phi"), "angle"),
    **dict.fromkeys(("speed", "spd", "vel", "velocity", "rate", "omega", "angvel"), "speed"),
    **dict.fromkeys(("torque", "trq", "tq", "tor", "moment", "mom", "effort"), "torque"),
    **dict.fromkeys(("force", "frc"), "force"),
}
PLACE_WORDS: Mapping[str, str] = {
    **dict.fromkeys(("pinion", "pin", "pn", "pinon"), "pinion"),
    **dict.fromkeys(("motor", "mot", "mtr", "assist", "emotor", "rotor"), "motor"),
    **dict.fromkeys(("tbar", "tb", "torsionbar", "torsion", "column", "col"), "tbar"),
    **dict.fromkeys(("handwheel", "hw", "sw", "steeringwheel", "wheel", "hwheel", "whl",
                     "stw"), "wheel"),
    **dict.fromkeys(("steer", "steering", "str", "strg"), "steer"),
    **dict.fromkeys(("rack", "load", "disturbance", "dist"), "rack"),
    **dict.fromkeys(("arm", "driver", "hand", "drv"), "arm"),
}
REF_WORDS = frozenset(("ref", "reference", "setpoint", "sp", "cmd", "command", "target",
                       "des", "desired", "demand", "dmd", "soll", "set"))
TIME_WORDS = frozenset(("time", "t", "timestamp", "timestamps", "stamp", "zeit", "ts"))
RATE_WORDS = frozenset(("fs", "samplerate", "sample_rate", "samplingrate", "sampling_rate",
                        "fsample", "srate", "rate_hz"))

#: (quantity, place, reference?) -> (signal, score, what the reading assumed or None).
RULES: Mapping[tuple[str, str | None, bool], tuple[str, int, str | None]] = {
    ("angle", "pinion", False): ("theta_p", 10, None),
    ("angle", "motor", False): ("theta_p", 6, "motor"),
    ("angle", "wheel", False): ("theta_s", 10, None),
    ("angle", "steer", False): ("theta_s", 4, "a steering angle read as the steering-wheel "
                                              "angle θs"),
    ("angle", "pinion", True): ("theta_p_ref", 10, None),
    ("angle", "steer", True): ("theta_p_ref", 8, None),
    ("angle", None, True): ("theta_p_ref", 6, "a reference angle read as the pinion "
                                              "position reference"),
    ("angle", "motor", True): ("theta_p_ref", 5, "motor"),
    ("speed", "pinion", False): ("omega_p", 10, None),
    ("speed", "motor", False): ("omega_p", 6, "motor"),
    ("speed", "wheel", False): ("omega_s", 10, None),
    ("speed", "steer", False): ("omega_s", 4, "a steering speed read as the steering-wheel "
                                              "speed ωs"),
    ("torque", "motor", False): ("M_mot", 10, None),
    ("torque", "motor", True): ("M_mot", 7, "a motor torque command read as the motor "
                                            "torque (the plant input u)"),
    ("torque", "tbar", False): ("M_tb", 10, None),
    ("torque", "steer", False): ("M_tb", 5, "a steering torque read as the torsion-bar "
                                            "sensor"),
    ("torque", "wheel", False): ("M_tb", 5, "a steering-wheel torque read as the torsion-bar "
                                            "sensor"),
    ("torque", "tbar", True): ("M_tb_ref", 10, None),
    ("torque", None, True): ("M_tb_ref", 5, "a torque reference read as the torsion-bar "
                                            "torque reference"),
    ("torque", "rack", False): ("M_d", 10, None),
    ("force", "rack", False): ("M_d", 5, "force"),
    ("torque", "arm", False): ("M_arm", 10, None),
}
#: Score of a name that is a canonical name itself (``theta_p``, ``M_mot_Nm``, ``mmot``).
EXACT_SCORE = 20
_QUANTITY_OF = {"theta_p": "angle", "theta_p_ref": "angle", "theta_s": "angle",
                "omega_p": "speed", "omega_s": "speed"}
_PLACE_SAID = {"pinion": "pinion", "motor": "motor", "tbar": "torsion-bar",
               "wheel": "steering-wheel", "steer": "steering", "rack": "rack",
               "arm": "driver's arm"}
_SI_UNIT = {"angle": "rad", "speed": "rad/s", "torque": "N·m", "force": "N"}


def _unit_key(text: str) -> str:
    """A unit spelling reduced to the keys of :data:`UNITS`: ``"N·m"``, ``"N m"`` -> ``"nm"``."""
    u = text.strip().lower().replace("per", "/").replace("^-1", "")
    u = re.sub(r"\s*/\s*", "/", u)
    u = re.sub(r"^(m|c|k)?n\s*[·*.\- ]\s*(m|cm|mm)$", lambda m: f"{m[1] or ''}n{m[2]}", u)
    return u.replace("deg/sec", "deg/s").replace("rad/sec", "rad/s")


def read_unit(text: str | None) -> tuple[str, float, str] | None:
    """(dimension, factor to SI, SI unit) of a unit spelling, None if unknown.

    >>> read_unit("deg/s")[0], round(read_unit("deg/s")[1] * 180 / math.pi, 12)
    ('speed', 1.0)
    >>> read_unit("mN·m")
    ('torque', 0.001, 'N·m')
    """
    if not text:
        return None
    return UNITS.get(_unit_key(text))


_BRACKET = re.compile(r"\s*[\[\(\{]([^\]\)\}]*)[\]\)\}]\s*$")
_CAMEL = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+|[°µ%]")
#: Unit suffixes written as two words: ``deg_s``, ``rad_s``, ``deg_per_s``.
_TWO_WORD_UNITS = {("deg", "s"): "deg/s", ("rad", "s"): "rad/s", ("rev", "min"): "rpm"}


@dataclass(frozen=True)
class NameReading:
    """A source name read as words: ``words`` (lower case) and the unit it states."""

    words: tuple[str, ...]
    unit: str | None


def read_name(name: str) -> NameReading:
    """Split a source name into lower-case words and a unit (bracketed or a suffix).

    >>> read_name("PinionAngle_deg")
    NameReading(words=('pinion', 'angle'), unit='deg')
    >>> read_name("pinion_speed[deg/s]")
    NameReading(words=('pinion', 'speed'), unit='deg/s')
    >>> read_name("MotTrq_mNm")
    NameReading(words=('mot', 'trq'), unit='mNm')
    >>> read_name("/eps/joint_states:position[1] pinion")
    NameReading(words=('eps', 'joint', 'states', 'position', '1', 'pinion'), unit=None)
    """
    unit = None
    m = _BRACKET.search(name)
    if m and not m.group(1).strip().isdigit():
        unit, name = m.group(1).strip(), name[:m.start()]
    chunks = [c for c in re.split(r"[^A-Za-z0-9°µ%]+", name) if c]
    if unit is None and len(chunks) >= 3 and (chunks[-2].lower(), chunks[-1].lower()) in \
            _TWO_WORD_UNITS:
        unit = _TWO_WORD_UNITS[(chunks[-2].lower(), chunks[-1].lower())]
        chunks = chunks[:-2]
    elif unit is None and len(chunks) >= 4 and chunks[-2].lower() == "per":
        unit, chunks = f"{chunks[-3]}/{chunks[-1]}", chunks[:-3]
    last = read_unit(chunks[-1]) if len(chunks) >= 2 else None
    if unit is None and last is not None and last[0] != "other" and (
            last[0] != "time" or all(c.lower() in TIME_WORDS for c in chunks[:-1])):
        unit, chunks = chunks[-1], chunks[:-1]  # time_s is seconds, theta_s is not
    words = [w.lower() for c in chunks for w in _CAMEL.findall(c)]
    if unit is None and len(words) >= 2 and words[-1] in ("deg", "rad", "nm", "rpm", "dps"):
        unit, words = words[-1], words[:-1]
    return NameReading(tuple(words), unit)


@dataclass(frozen=True)
class SignalGuess:
    """One entry of a drafted map: which source becomes ``signal``, and why.

    Attributes
    ----------
    signal : str
        Canonical name.
    source : str
    scale : float
        value_SI = scale · raw (the offset is 0).
    score : int
        Strength of the reading (20: the name is the canonical name; 10: place and
        quantity named; lower: a weaker reading).
    reason : str
        What the name was read as and where the scale comes from.
    alternatives : tuple of str
        Other sources read as the same signal, lower or equal in score.
    review : str or None
        What the user must still do (a motor-side angle needs ``scale/i_mot``, a rack force
        the pinion radius), None when nothing.
    """

    signal: str
    source: str
    scale: float
    score: int
    reason: str
    alternatives: tuple[str, ...] = ()
    review: str | None = None

    def entry(self):
        """The map entry: the source, or ``{source, scale}`` when it converts."""
        return self.source if self.scale == 1.0 else {"source": self.source, "scale": self.scale}


def _exact_name(src: LogSource) -> str | None:
    """The canonical name a source carries itself (a column ``theta_p``, a field ``M_mot``,
    a topic ``/steering/M_mot`` with a ``value``/``data`` field), or None."""
    canon = {s.replace("_", "").lower(): s for s in SIGNALS}
    topic, sep, field = src.source.rpartition(":")
    parts = [field] if sep else [src.source]
    if sep and field in ("value", "data"):
        parts = [topic.rsplit("/", 1)[-1]]
    for part in parts:
        last = re.split(r"[./]", part)[-1]
        for key in (last, "".join(read_name(last).words)):  # theta_s itself, then theta_p_deg
            name = canon.get(re.sub(r"[^a-z0-9]", "", key.lower()))
            if name is not None:
                return name
    return None


def _reading(words: tuple[str, ...], unit_dim: str | None):
    """(quantity, place, is_reference) named by the words (the unit's dimension if none)."""
    quantities = [QUANTITY_WORDS[w] for w in words if w in QUANTITY_WORDS]
    quantity = "speed" if "speed" in quantities else (quantities[0] if quantities else None)
    if quantity is None and unit_dim in ("angle", "speed", "torque", "force"):
        quantity = unit_dim
    places = [PLACE_WORDS[w] for w in words if w in PLACE_WORDS]
    if "steer" in places and "wheel" in places:
        places = ["wheel"]
    if "torsion" in words or "tbar" in words:
        places = ["tbar"] + places
    place = next((p for p in ("motor", "pinion", "tbar", "wheel", "rack", "arm", "steer")
                  if p in places), None)
    return quantity, place, any(w in REF_WORDS for w in words)


def _candidate(src: LogSource) -> SignalGuess | None:
    """The signal a source's name reads as, with scale and reason, or None."""
    if not src.numeric or src.scalar:
        return None
    reading = read_name(src.label)
    unit_text = src.unit or reading.unit
    unit = read_unit(unit_text)
    exact = _exact_name(src)
    if exact is not None:
        signal, score, note = exact, EXACT_SCORE, None
        quantity = _QUANTITY_OF.get(exact, "torque")
        said = "the canonical name"
    else:
        quantity, place, ref = _reading(reading.words, unit[0] if unit else None)
        if quantity is None and place == "tbar" and not ref:
            quantity = "torque"  # a torsion bar's sensor measures its torque
        rule = RULES.get((quantity, place, ref)) if quantity else None
        if rule is None:
            return None
        signal, score, note = rule
        said = " ".join(w for w in (_PLACE_SAID.get(place), "reference" if ref else None,
                                    quantity) if w)
    if unit_text and unit is None:
        return SignalGuess(signal, src.source, 1.0, score - 3,
                           f"{said}; unit {unit_text!r} unknown: scale 1 kept, check it",
                           review=f"unknown unit {unit_text!r}")
    if unit is not None and unit[0] != ("force" if note == "force" else quantity):
        return None  # a unit of another quantity (V, A, m/s, ...): not this signal
    if unit is None:
        scale = 1.0
        conv = f"no unit stated: taken as {_SI_UNIT.get(quantity, 'SI')}"
    else:
        scale = unit[1]
        conv = (f"unit {unit_text}" if scale == 1.0
                else f"unit {unit_text} -> {unit[2]} (x{scale:.12g})")
    reason = f"{said}; {conv}"
    review = None
    if note == "motor":
        review = ("motor-side: the pinion is the motor over the gear, multiply scale by "
                  "1/i_mot")
    elif signal == "M_mot" and "assist" in reading.words:
        review = ("an assist torque may be stated at the pinion (i_mot * M_mot): if so, "
                  "multiply scale by 1/i_mot")
    elif note == "force":
        review = ("a rack force: M_d is the rack torque at the pinion (N·m), multiply scale "
                  "by the pinion radius (m)")
    elif note:
        reason = f"{note}; {reason}"
    return SignalGuess(signal, src.source, scale, score, reason, review=review)


@dataclass(frozen=True)
class TimeGuess:
    """The time base of a drafted map: a ``time`` source (seconds per unit ``scale``) or an
    ``fs`` variable (a ``.mat`` scalar holding the rate)."""

    source: str
    scale: float | None
    reason: str
    is_rate: bool = False

    def entry(self) -> tuple[str, object]:
        """The map's key and value: ``("time", "t")``, ``("time", {source, scale})``,
        ``("fs", "Fs")``."""
        if self.is_rate:
            return "fs", self.source
        if self.scale is None:
            return "time", self.source
        return "time", {"source": self.source, "scale": self.scale}


def _time_guess(src: LogSource) -> tuple[int, TimeGuess] | None:
    """Read a column or variable as the time base (``time``, ``t``, ``time_s``, ``Fs``)."""
    if not src.numeric:
        return None
    if src.scalar:
        if re.sub(r"[^a-z_]", "", src.source.lower()) in RATE_WORDS:
            return 1, TimeGuess(src.source, None, "a scalar named as a sample rate (Hz)",
                                is_rate=True)
        return None
    reading = read_name(src.source)
    if not reading.words or not all(w in TIME_WORDS or w == "log" for w in reading.words):
        return None
    unit = read_unit(reading.unit)
    if reading.unit and (unit is None or unit[0] != "time"):
        return None
    scale = unit[1] if unit else default_time_scale(src.source)
    score = 10 if src.source in DEFAULT_TIME_NAMES else 5
    implied = default_time_scale(src.source)
    what = "seconds" if scale == 1.0 else f"{reading.unit or 'ns'} (x{scale:g} s)"
    return score, TimeGuess(src.source, None if scale == implied else scale,
                            f"the time base; {what}")


def _assign(sources: Sequence[LogSource]) -> dict[str, SignalGuess]:
    """The best-scored source of each signal, a source used once (ties: file order)."""
    cands = [c for c in (_candidate(s) for s in sources) if c is not None]
    order = sorted(range(len(cands)), key=lambda i: -cands[i].score)
    chosen: dict[str, SignalGuess] = {}
    used: set[str] = set()
    for i in order:
        c = cands[i]
        if c.signal in chosen or c.source in used:
            continue
        chosen[c.signal] = c
        used.add(c.source)
    out = {}
    for sig, g in chosen.items():
        others = [c for c in cands if c.signal == sig and c.source not in used]
        if others:
            tie = [c.source for c in others if c.score == g.score]
            note = "; ".join(
                [f"also read as {sig}: " + ", ".join(f"{c.source!r} (score {c.score})"
                                                     for c in others)]
                + ([f"a tie with {', '.join(map(repr, tie))}: the first in the file taken"]
                   if tie else []))
            g = SignalGuess(g.signal, g.source, g.scale, g.score, f"{g.reason}; {note}",
                            tuple(c.source for c in others), g.review)
        out[sig] = g
    return out


@dataclass(frozen=True)
class MapDraft:
    """A signal map drafted from the names in a log (:func:`draft_signal_map`).

    Attributes
    ----------
    files : tuple of str
    format : str
        As :func:`sysid.io.detect_format` names it.
    guesses : tuple of SignalGuess
        One per signal found, in the order of :data:`SIGNALS`.
    time : TimeGuess or None
        The time base (tables and ``.mat`` files; MCAP and MDF4 carry their own stamps).
    unmatched : tuple of str
        Sources of the file(s) not used, with what they hold when not a numeric signal.
    missing : tuple of str
        Canonical signals no source was read as.
    not_signals : tuple of str
        The unmatched sources that are no numeric signal (text, scalars, structs).
    """

    files: tuple[str, ...]
    format: str
    guesses: tuple[SignalGuess, ...]
    time: TimeGuess | None
    unmatched: tuple[str, ...]
    missing: tuple[str, ...]
    not_signals: tuple[str, ...] = ()

    @property
    def mapping(self) -> dict:
        """The signal map (a new dict each time), as :func:`sysid.load` takes it."""
        out: dict = {}
        if self.time is not None:
            key, value = self.time.entry()
            out[key] = value
        for g in self.guesses:
            out[g.signal] = g.entry()
        return out

    def __getitem__(self, signal: str) -> SignalGuess:
        for g in self.guesses:
            if g.signal == signal:
                return g
        raise KeyError(signal)

    @property
    def problems(self) -> tuple[str, ...]:
        """Why a fit cannot run on the map as drafted (empty when it can)."""
        found = {g.signal for g in self.guesses}
        out = []
        if not found & {"M_mot", "theta_p_ref"}:
            out.append("no input: neither the motor torque M_mot nor a closed loop's "
                       "reference theta_p_ref")
        if not found & set(FIT_OUTPUTS):
            out.append("none of the fitted outputs theta_p, omega_p, M_tb")
        if self.format in ("csv", "parquet", "mat", "mat73") and self.time is None:
            out.append("no time base: set time = \"<source>\" or fs = <Hz>")
        return tuple(out)

    @property
    def fit_ready(self) -> bool:
        """Whether the map holds what a fit needs: an input (M_mot, or theta_p_ref of a
        closed loop), one of the outputs theta_p, omega_p, M_tb, and a time base."""
        return not self.problems

    @property
    def reviews(self) -> tuple[str, ...]:
        """What the user must still adjust by hand, one line per signal."""
        return tuple(f"{g.signal}: {g.review}" for g in self.guesses if g.review)

    def summary(self) -> dict:
        """JSON-safe: the map, every guess with its reason, unmatched, missing, problems."""
        return {
            "files": list(self.files), "format": self.format, "map": self.mapping,
            "guesses": {g.signal: {"source": g.source, "scale": g.scale, "score": g.score,
                                   "reason": g.reason, "alternatives": list(g.alternatives),
                                   "review": g.review} for g in self.guesses},
            "time": None if self.time is None else {"source": self.time.source,
                                                    "reason": self.time.reason},
            "unmatched": list(self.unmatched), "not_signals": list(self.not_signals),
            "missing": list(self.missing),
            "fit_ready": self.fit_ready, "problems": list(self.problems),
            "reviews": list(self.reviews),
        }

    def to_toml(self) -> str:
        """The map as a TOML file, each guess's reason and the unused sources as comments.

        ``tomllib.loads(draft.to_toml()) == draft.mapping``.
        """
        names = ", ".join(os.path.basename(f) for f in self.files)
        lines = [f"# Signal map drafted by `sysid map` from {names} ({self.format}).",
                 "# Every entry is a guess from the source's name: check each one.",
                 "# value_SI = scale * raw + offset (docs/signal-maps.md).", ""]
        if self.format == "mcap":
            lines.append('# time: the MCAP log_time of each message (the default; '
                         '"publish_time" or "header" also possible)')
        elif self.format == "mdf":
            lines.append("# time: each MDF4 channel's own time base")
        elif self.time is not None:
            key, value = self.time.entry()
            lines.append(f"{key} = {_toml_value(value)}  # {_comment(self.time.reason)}")
        else:
            lines.append('# time: no time column found; set time = "<source>" or fs = <Hz>')
        for g in self.guesses:
            lines.append(f"{g.signal} = {_toml_value(g.entry())}  # {_comment(g.reason)}")
            if g.review:
                lines.append(f"# CHECK {g.signal}: {_comment(g.review)}")
        if self.missing:
            lines += ["", f"# not found: {', '.join(self.missing)}"]
        for p in self.problems:
            lines.append(f"# a fit needs: {_comment(p)}")
        if self.unmatched:
            lines += ["", "# sources not used:"]
            lines += [f"#   {_toml_value(u)}" + (" (not a numeric signal)"
                                                  if u in self.not_signals else "")
                      for u in self.unmatched]
        return "\n".join(lines) + "\n"


def _comment(text: str) -> str:
    return " ".join(str(text).split())


def _toml_value(value) -> str:
    """A string, number or ``{source, scale}`` table in TOML (basic strings as JSON)."""
    import json

    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return repr(float(value))


def _draft_one(path: str, fmt: str) -> MapDraft:
    sources = list_sources(path, fmt)
    if not sources:
        raise LogFormatError(f"{path}: no columns, variables, channels or topics to map")
    guesses = _assign(sources)
    time = None
    if fmt in ("csv", "parquet", "mat", "mat73"):
        times = [t for t in (_time_guess(s) for s in sources) if t is not None]
        if times:
            time = max(times, key=lambda st: st[0])[1]
    used = {g.source for g in guesses.values()} | ({time.source} if time else set())
    unmatched = tuple(s.source for s in sources if s.source not in used)
    not_signals = tuple(s.source for s in sources
                        if s.source not in used and (s.scalar or not s.numeric))
    return MapDraft((path,), fmt, tuple(guesses[n] for n in SIGNALS if n in guesses), time,
                    unmatched, tuple(n for n in SIGNALS if n not in guesses), not_signals)


def draft_signal_map(path_or_paths: str | os.PathLike | Sequence[str | os.PathLike]
                     ) -> MapDraft:
    """Draft a signal map for a log (or several logs of one layout) from its source names.

    Parameters
    ----------
    path_or_paths : path or sequence of paths
        MCAP, CSV, Parquet, MATLAB ``.mat`` or MDF4 files.  Only names are read: a CSV's
        first lines, a Parquet schema, a ``.mat`` directory, the MDF4 channel tree, one
        message per MCAP channel.  Several files must draft to the same map.

    Returns
    -------
    MapDraft
        ``.mapping`` is the map (docs/signal-maps.md), ``.to_toml()`` the file with its
        reasons; ``.fit_ready`` whether it holds what a fit needs.

    Raises
    ------
    LogFormatError
        A file that cannot be read, or holds nothing to map.
    SignalMapError
        Several files whose names draft to different maps (the message names the
        difference).

    References
    ----------
    The canonical signals are those of the plant model of the paper, section II-A,
    eq. (1)-(2): u = M_mot, y = [ωs, θp, ωp, M_tb], d = [M_arm, M_d].

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "bench.csv"
    >>> _ = p.write_text("Time,PinionAngle_deg,MotTrq_Nm,Voltage\\n0,1,2,3\\n0.001,1,2,3\\n")
    >>> d = draft_signal_map(p)
    >>> d.mapping["theta_p"]["scale"] == math.pi / 180, d.mapping["M_mot"], d.mapping["time"]
    (True, 'MotTrq_Nm', 'Time')
    >>> d.unmatched, d.fit_ready
    (('Voltage',), True)
    """
    from sysid.io.api import detect_format

    paths = ([os.fspath(path_or_paths)] if isinstance(path_or_paths, str | os.PathLike)
             else [os.fspath(p) for p in path_or_paths])
    if not paths:
        raise LogFormatError("no log given to draft a signal map from")
    drafts = [_draft_one(p, detect_format(p)) for p in paths]
    first = drafts[0]
    for d in drafts[1:]:
        diff = _difference(first, d)
        if diff:
            raise SignalMapError(f"{d.files[0]} and {first.files[0]} need different maps: "
                                 f"{diff}; draft a map for each")
    unmatched = tuple(dict.fromkeys(u for d in drafts for u in d.unmatched))
    not_signals = tuple(dict.fromkeys(u for d in drafts for u in d.not_signals))
    return MapDraft(tuple(paths), first.format, first.guesses, first.time, unmatched,
                    first.missing, not_signals)


def _say(m: dict, key: str) -> str:
    return f"{key} = {_toml_value(m[key])}" if key in m else f"no {key}"


def _difference(a: MapDraft, b: MapDraft) -> str:
    """The first entry in which two drafts differ, in words ('' when they agree)."""
    ma, mb = a.mapping, b.mapping
    for key in dict.fromkeys([*ma, *mb]):
        if ma.get(key) != mb.get(key):
            return (f"{_say(mb, key)} in {os.path.basename(b.files[0])}, {_say(ma, key)} in "
                    f"{os.path.basename(a.files[0])}")
    return ""

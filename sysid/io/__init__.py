"""Loading logs into one uniform :class:`~sysid.recording.Recording`.

``load(path, signals=None, *, rate_hz=None, time_source="log_time")`` reads MCAP (JSON, ROS 2
CDR, protobuf), CSV, Parquet, MATLAB .mat v5/v7.3 and ASAM MDF4 files through a signal map
(DESIGN.md); ``load_many`` reads several with one progress bar.
"""

from sysid.io.api import detect_format, load, load_many
from sysid.io.signal_map import SignalMap, SignalSpec, default_map, parse_signal_map
from sysid.recording import Gap, Recording, RecordingMetadata

__all__ = [
    "Gap",
    "Recording",
    "RecordingMetadata",
    "SignalMap",
    "SignalSpec",
    "default_map",
    "detect_format",
    "load",
    "load_many",
    "parse_signal_map",
]

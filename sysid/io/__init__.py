"""Loading logs into one uniform :class:`~sysid.recording.Recording`.

``load(path, signals=None, *, rate_hz=None, time_source="log_time", max_inflate_bytes=None)``
reads MCAP (JSON, ROS 2 CDR, protobuf), CSV, Parquet, MATLAB .mat v5/v7.3 and ASAM MDF4 files
through a signal map (docs/architecture.md); ``load_many`` reads several with one progress
bar.  Every size a file declares is checked before it is inflated (``limits``).

Modules
-------
``api``            load, load_many, format detection, assembling the Recording
``signal_map``     the signal-map format (dict / TOML) and the default map
``map_sources``    the sources a file offers a map (columns, variables, channels, fields)
``map_draft``      a map drafted from those names (``sysid map``)
``mcap_container`` MCAP container: summary via the mcap library, chunks, record scanning
``mcap_decode``    batch decoders (CDR Float64 / JointState, JSON) and library fallbacks
``mcap_load``      map resolution per channel, streaming decode, two-process split
``tabular``        CSV (separator and decimal-comma detection) and Parquet
``matlab``         .mat v4/v5 (scipy.io) and v7.3 (h5py)
``mat_bounds``     MAT v5 variable headers and HDF5 links, storage and shapes, checked first
``limits``         the inflate limit (max(64 x file size, 256 MiB); SYSID_MAX_INFLATE)
``mdf``            ASAM MDF4 (asammdf, optional)
``timebase``       per-channel clean-up, rate and jitter, common grid, anti-alias, gaps
``raw``            the intermediate between readers and the time base; units; metadata
``messages``       values quoted in error messages, spelled plainly (no numpy reprs); one
                   line each; an error after a truncation names the truncation first
"""

from sysid.lazy import lazy_names

# resolved on first use: a module of the package (the parameter file's writer, the
# atomic writer) is imported without the readers and pandas, which a fit does not need
_LAZY = {
    **dict.fromkeys(("detect_format", "load", "load_many"), "sysid.io.api"),
    **dict.fromkeys(("SignalMap", "SignalSpec", "default_map", "parse_signal_map"),
                    "sysid.io.signal_map"),
    **dict.fromkeys(("Gap", "Recording", "RecordingMetadata"), "sysid.recording"),
}
__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_names(__name__, _LAZY)

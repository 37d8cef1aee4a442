"""MATLAB .mat files: v4/v5 through :func:`scipy.io.loadmat`, v7.3 (HDF5) through h5py."""

from __future__ import annotations

import os
import re

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io.limits import Budget, InflateLimit, inflate_limit
from sysid.io.mat_bounds import check_hdf5, check_mat5, dataset_bytes, dataset_part
from sysid.io.messages import one_line
from sysid.io.raw import (
    DEFAULT_TIME_NAMES,
    RawLog,
    RawSignal,
    default_time_scale,
    pick,
    time_to_ns,
    uniform_stamps,
)
from sysid.io.signal_map import SignalMap

__all__ = ["read_mat"]

_SOURCE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_.]*)\s*(?:\[(\d+)\])?\s*$")


def _split(source: str, where: str) -> tuple[list[str], int | None]:
    m = _SOURCE.match(source)
    if m is None:
        raise SignalMapError(f"{where}: source {source!r}; expected 'var', 'var[i]' or "
                             f"'struct.field'")
    return m.group(1).split("."), (int(m.group(2)) if m.group(2) is not None else None)


class _V5:
    def __init__(self, path: str, budget: Budget) -> None:
        import scipy.io

        check_mat5(path, budget)
        try:
            self.vars = scipy.io.loadmat(path, simplify_cells=True)
        except (ValueError, TypeError, OSError, NotImplementedError, KeyError, NameError,
                scipy.io.matlab.MatReadError) as exc:  # NameError: scipy on unknown classes
            raise LogFormatError(f"{path}: not a readable MAT file ({one_line(exc)})") from None
        self.names = sorted(k for k in self.vars if not k.startswith("__"))

    def get(self, parts: list[str]):
        obj = self.vars
        for p in parts:
            if not isinstance(obj, dict) or p not in obj:
                return None
            obj = obj[p]
        return obj


class _V73:
    def __init__(self, path: str, budget: Budget) -> None:
        import h5py

        try:
            self.f = h5py.File(path, "r")
        except OSError as exc:
            raise LogFormatError(f"{path}: not a readable MAT v7.3 / HDF5 file "
                                 f"({one_line(exc)})") from None
        self.budget = budget
        self.counted: set[str] = set()
        try:
            check_hdf5(self.f, budget)
        except BaseException:
            self.f.close()
            raise
        self.names = sorted(k for k in self.f.keys() if not k.startswith("#"))

    def get(self, parts: list[str]):
        import h5py

        obj = self.f
        for p in parts:
            if not isinstance(obj, h5py.Group) or p not in obj:
                return None
            obj = obj[p]
        if not isinstance(obj, h5py.Dataset):
            return None
        if obj.name not in self.counted:  # the file's total: what is read, once each
            self.counted.add(obj.name)
            self.budget.add_bytes(dataset_part(obj.name, obj), dataset_bytes(obj))
        # HDF5 stores MATLAB's column-major arrays with reversed dimensions
        return np.asarray(obj[()]).T


def read_mat(path: str | os.PathLike, smap: SignalMap, fmt: str,
             limit: InflateLimit | None = None) -> RawLog:
    """Read the mapped variables of a .mat file.

    Sources are variable names, ``var[i]`` for a row (or column) of a matrix, or
    ``struct.field``; the time base is the map's ``time`` variable (seconds unless
    ``{source, scale}``), ``fs`` (number or scalar variable), or a variable named ``t``/``time``.

    Raises
    ------
    MissingSignalError
        Variable absent (lists the variables present).
    LogFormatError
        Unreadable file, non-numeric or mismatched variables, no time base; a variable or
        dataset over the inflate limit (``limit``, default
        :func:`sysid.io.limits.inflate_limit`), checked before it is inflated; an HDF5
        external link, external storage or virtual dataset (see :mod:`sysid.io.mat_bounds`).
    """
    path = os.fspath(path)
    budget = Budget(limit if limit is not None else inflate_limit(path))
    mat = _V73(path, budget) if fmt == "mat73" else _V5(path, budget)
    listing = ", ".join(mat.names[:60])
    try:
        found = []
        for s in smap.specs:
            parts, idx = _split(s.source, f"{path}: signal {s.name!r}")
            arr = mat.get(parts)
            if arr is None:
                if smap.is_default:
                    continue
                raise MissingSignalError(
                    f"{path}: signal {s.name!r}: variable {s.source!r} not in the file; it "
                    f"has {listing}")
            found.append((s, arr, idx))
        if not found:
            raise MissingSignalError(f"{path}: none of the canonical signals is a variable; "
                                     f"the file has {listing}; pass a signal map (draft "
                                     f"one with: sysid map {path})")
        values = [(s, pick(arr, idx, f"{path}: {s.source!r}")) for s, arr, idx in found]
        n = values[0][1].size
        for s, v in values:
            if v.size != n:
                raise LogFormatError(f"{path}: {s.source!r} has {v.size} samples, "
                                     f"{values[0][0].source!r} has {n}; expected equal lengths")
        fs = smap.fs
        if isinstance(fs, str):
            arr = mat.get(fs.split("."))
            if arr is None:
                raise MissingSignalError(f"{path}: fs variable {fs!r} not in the file; it has "
                                         f"{listing}")
            a = np.asarray(arr, dtype=np.float64).ravel()
            if a.size != 1 or not np.isfinite(a[0]) or a[0] <= 0:
                raise LogFormatError(f"{path}: fs variable {fs!r} = {a[:4]}; expected one "
                                     f"positive number")
            fs = float(a[0])
        if fs is not None:
            t_ns = uniform_stamps(n, fs)
            time_source = "fs"
        else:
            tname = smap.time
            if tname is None:
                tname = next((c for c in DEFAULT_TIME_NAMES if mat.get([c]) is not None), None)
                if tname is None:
                    raise LogFormatError(
                        f"{path}: no time variable (looked for {', '.join(DEFAULT_TIME_NAMES)});"
                        f" give time or fs in the signal map; the file has {listing}")
            parts, idx = _split(tname, f"{path}: time")
            arr = mat.get(parts)
            if arr is None:
                raise MissingSignalError(f"{path}: time variable {tname!r} not in the file; "
                                         f"it has {listing}")
            raw_t = np.squeeze(np.asarray(arr))
            if idx is not None or raw_t.ndim != 1:
                raw_t = pick(arr, idx, f"{path}: time {tname!r}")
            if raw_t.size != n:
                raise LogFormatError(f"{path}: time {tname!r} has {raw_t.size} samples, the "
                                     f"signals {n}")
            scale = smap.time_scale if smap.time_scale is not None else default_time_scale(
                parts[-1])
            t_ns = time_to_ns(raw_t, scale, f"{path}: time {tname!r}")
            time_source = tname
        signals = {s.name: RawSignal(t_ns, s.apply(v), s.source) for s, v in values}
    finally:
        if isinstance(mat, _V73):
            mat.f.close()
    return RawLog(fmt, signals, time_source, sort=False)

"""Helpers shared by the CLI verbs: JSON output, progress on stderr, argument parsing,
output paths checked before the work starts."""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from sysid.progress import Progress

T = TypeVar("T")


def json_safe(obj: Any) -> Any:
    """Convert numpy scalars/arrays and NaN/inf to JSON-safe Python values (NaN -> None)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout (NaN and inf written as null)."""
    sys.stdout.write(json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def parse_float_list(text: str, *, name: str) -> list[float]:
    """Parse ``"0,0.03,0.1"`` into floats; raise ValueError naming the option otherwise."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: expected finite comma-separated numbers, got {text!r}")
    return values


def track(items: Iterable[T], total: int, label: str) -> Iterator[T]:
    """Iterate ``items`` while drawing a progress bar on stderr (if it is a terminal)."""
    with Progress(total, label) as bar:
        for item in items:
            yield item
            bar.advance()


def _writable_ancestor(path: Path, option: str, wanted: Path) -> None:
    """The nearest existing ancestor of ``path`` (itself included) is a writable directory."""
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(f"{option} {wanted}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionError(f"{option} {wanted}: the directory {probe} is not writable")


def check_output_dir(path: str | os.PathLike, option: str) -> Path:
    """``path`` can be used (or created) as an output directory; raise an OSError otherwise.

    The errors (FileExistsError, NotADirectoryError, PermissionError) carry a one-line
    message that names ``option`` and the path. Nothing is created.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise FileExistsError(f"{option} {p}: exists and is a file, not a directory")
    _writable_ancestor(p, option, p)
    return p


def check_output_file(path: str | os.PathLike, option: str) -> Path:
    """``path`` can be written as a file (an existing file is replaced); raise otherwise.

    A directory at ``path``, a file where one of its parent directories should be or a
    parent that cannot be written raise IsADirectoryError, NotADirectoryError or
    PermissionError with a one-line message naming ``option``. Nothing is created.
    """
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{option} {p}: is a directory, expected a file name")
    _writable_ancestor(p.parent, option, p)
    return p


def read_params(path: str | os.PathLike, option: str = "--params"):
    """Read a parameter file, with a one-line error naming it when it is not TOML text."""
    from sysid.errors import ParameterError
    from sysid.io.paramfile import read_parameter_file

    try:
        return read_parameter_file(path)
    except UnicodeDecodeError:
        raise ParameterError(
            f"{option} {path}: expected a parameter file (TOML text, as written by "
            "`sysid fit`), found binary data"
        ) from None


def resolve_system(system: str | None, params_file: str | None):
    """(system, SteeringParameters) from --system and/or --params; a clash is an error."""
    from sysid.errors import ParameterError
    from sysid.system import presets

    if params_file:
        pf = read_params(params_file)
        if system and system != pf.system:
            raise ParameterError(
                f"--system {system} contradicts the parameter file's system {pf.system!r}"
            )
        return pf.system, pf.parameters
    if not system:
        raise ParameterError("give --system {epas,ffb} or --params FILE")
    return system, presets.parameters_for(system)

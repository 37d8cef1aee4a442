"""Helpers shared by the CLI verbs: JSON output, progress on stderr, argument parsing."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable, Iterator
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


def resolve_system(system: str | None, params_file: str | None):
    """(system, SteeringParameters) from --system and/or --params; a clash is an error."""
    from sysid.errors import ParameterError
    from sysid.io.paramfile import read_parameter_file
    from sysid.system import presets

    if params_file:
        pf = read_parameter_file(params_file)
        if system and system != pf.system:
            raise ParameterError(
                f"--system {system} contradicts the parameter file's system {pf.system!r}"
            )
        return pf.system, pf.parameters
    if not system:
        raise ParameterError("give --system {epas,ffb} or --params FILE")
    return system, presets.parameters_for(system)

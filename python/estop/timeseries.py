"""Time series in files other tools open beside estop's CSV: ASAM MDF 4 (``.mf4``, asammdf's
viewer and every MDF tool; ``estop[mf4]``) and MCAP (``.mcap``, Foxglove; JSON messages with a
JSON schema, ``estop[ros]``), so that a simulated or replayed stop opens next to the real
drive.

One call writes one file from named columns (a time column and the others, each with its
unit). The file is written beside its final name and renamed into place once complete, so a
failure leaves nothing half-written.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop._core import EstopError

#: The formats and the optional extra each needs.
FORMATS = {"mf4": "mf4", "mcap": "ros"}
#: The MCAP topic of a time series.
TOPIC = "/estop/timeseries"


class OutputFormatError(EstopError, ValueError):
    """A time-series format that is unknown, or whose library is not installed."""


def check_format(fmt: str) -> str:
    """``fmt`` if this environment can write it; else an :class:`OutputFormatError` saying what
    to install (called before a run, so that nothing is computed or written in vain)."""
    if not isinstance(fmt, str):
        raise TypeError(f"`fmt`: expected one of {', '.join(FORMATS)}, got {type(fmt).__name__}")
    if fmt not in FORMATS:
        raise OutputFormatError(f"`fmt`: {fmt!r} is not one of {', '.join(FORMATS)}")
    module = {"mf4": "asammdf", "mcap": "mcap"}.get(fmt)
    if module is not None:
        try:
            __import__(module)
        except ImportError:
            raise OutputFormatError(
                f"`fmt`: writing {fmt} needs {module}: pip install 'estop[{FORMATS[fmt]}]'"
            ) from None
    return fmt


@contextmanager
def _atomic(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed onto it when the block completes."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _is_text(values: npt.NDArray[Any]) -> bool:
    return values.dtype.kind in "USO"


def _write_mf4(
    path: Path,
    time: str,
    columns: Mapping[str, npt.NDArray[Any]],
    units: Mapping[str, str],
    start: datetime,
    comment: str,
) -> None:
    from asammdf import MDF, Signal

    t = np.asarray(columns[time], dtype=float)
    signals = []
    for name, values in columns.items():
        if name == time:
            continue
        text = _is_text(np.asarray(values))
        samples = np.char.encode(np.asarray(values).astype(str)) if text else np.asarray(values)
        signals.append(
            Signal(
                samples,
                t,
                name=name,
                unit=units.get(name, ""),
                # A string channel needs its encoding stated.
                encoding="utf-8" if text else None,
            )
        )
    mdf = MDF(version="4.10")
    mdf.header.start_time = start
    mdf.append(signals, comment=comment)
    mdf.save(path, overwrite=True)
    mdf.close()


def _write_mcap(
    path: Path,
    time: str,
    columns: Mapping[str, npt.NDArray[Any]],
    units: Mapping[str, str],
    start: datetime,
    comment: str,
) -> None:
    from mcap.writer import Writer

    kinds = {n: "string" if _is_text(np.asarray(v)) else "number" for n, v in columns.items()}
    schema = {
        "type": "object",
        "title": comment,
        "properties": {
            n: {"type": [kinds[n], "null"], "description": units.get(n, "")} for n in columns
        },
    }
    origin_ns = round(start.timestamp() * 1e9)
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="estop")
        schema_id = writer.register_schema(
            name="estop.TimeSeries", encoding="jsonschema", data=json.dumps(schema).encode()
        )
        channel = writer.register_channel(
            topic=TOPIC,
            message_encoding="json",
            schema_id=schema_id,
            metadata={f"unit.{n}": u for n, u in units.items() if u},
        )
        names = list(columns)
        times = np.asarray(columns[time], dtype=float)
        for k, row in enumerate(zip(*columns.values(), strict=True)):
            record = {
                n: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for n, v in zip(
                    names, (x.item() if hasattr(x, "item") else x for x in row), strict=True
                )
            }
            at = origin_ns + round(float(times[k]) * 1e9)
            writer.add_message(
                channel_id=channel,
                log_time=at,
                publish_time=at,
                sequence=k,
                data=json.dumps(record).encode(),
            )
        writer.finish()  # type: ignore[no-untyped-call]


def write(
    path: str | Path,
    columns: Mapping[str, npt.ArrayLike],
    units: Mapping[str, str],
    *,
    fmt: str,
    time: str = "t",
    start: datetime | None = None,
    comment: str = "estop time series",
) -> Path:
    """Writes the time series ``columns`` (equal lengths; ``time`` is the time column, s) to
    ``path`` in ``fmt`` (``mf4`` or ``mcap``), with each column's unit from ``units``.

    ``start``: the absolute time of ``time = 0`` (MF4's start time, MCAP's log times); the
    epoch by default. Returns the path written."""
    check_format(fmt)
    if not isinstance(path, str | Path):
        raise TypeError(f"`path`: expected a path, got {type(path).__name__}")
    for argument, mapping in (("columns", columns), ("units", units)):
        if not isinstance(mapping, Mapping):
            raise TypeError(
                f"`{argument}`: expected a dict by column, got {type(mapping).__name__}"
            )
    if not isinstance(comment, str):
        raise TypeError(f"`comment`: expected text, got {type(comment).__name__}")
    if start is not None and not isinstance(start, datetime):
        raise TypeError(f"`start`: expected a datetime, got {type(start).__name__}")
    target = Path(path)
    arrays = {str(n): np.asarray(v) for n, v in columns.items()}
    if time not in arrays:
        raise OutputFormatError(f"`columns`: no time column {time!r}")
    lengths = {len(v) for v in arrays.values()}
    if len(lengths) != 1:
        raise OutputFormatError(f"`columns`: columns of different lengths {sorted(lengths)}")
    origin = start if start is not None else datetime.fromtimestamp(0, UTC)
    with _atomic(target) as tmp:
        if fmt == "mf4":
            _write_mf4(tmp, time, arrays, units, origin, comment)
        else:
            _write_mcap(tmp, time, arrays, units, origin, comment)
    return target


__all__ = ["FORMATS", "TOPIC", "OutputFormatError", "check_format", "write"]

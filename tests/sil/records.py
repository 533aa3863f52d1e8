"""Where the SIL tests leave their results: the measured figures and the gateway's own records.

``OUT`` (``$ESTOP_SIL_OUT``, default ``out/sil``) receives each test's JSON figures and, through
:func:`save_gateway_records`, the candump log the gateway wrote during the run and the
configuration it ran with, so that a recorded stop can be analysed (and replayed) afterwards.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from tests.sil.binary import ROOT

OUT = Path(os.environ.get("ESTOP_SIL_OUT", ROOT / "out" / "sil"))


def candump_path(config: Path) -> Path:
    """The candump log a SIL test's configuration points the gateway at (frames.log beside it)."""
    return config.parent / "frames.log"


def save_gateway_records(config: Path, name: str) -> dict[str, str]:
    """Copies the run's candump log and configuration to ``OUT/<name>.candump.log`` and
    ``OUT/<name>.gateway.toml``; returns their names in ``OUT`` (for the test's JSON)."""
    OUT.mkdir(parents=True, exist_ok=True)
    log = OUT / f"{name}.candump.log"
    toml = OUT / f"{name}.gateway.toml"
    shutil.copyfile(candump_path(config), log)
    shutil.copyfile(config, toml)
    return {"candump": log.name, "config": toml.name}

"""The aarch64 wheel, installed (with numpy's aarch64 wheel) into the directory given, imported
by an aarch64 CPython under qemu: `make wheel-aarch64` runs it isolated (``-I -S``, from a
temporary directory), so that nothing of the source tree is on the path.

It plans the README's stop (its friction utilisation, 0.44 as on x86-64), round-trips a frame
through the compiled codec and reads the shipped DBC.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path


def main(site: str) -> None:
    sys.path.insert(0, site)
    import estop
    import estop.can

    assert platform.machine() == "aarch64", platform.machine()
    core = Path(estop._core.__file__)
    assert core.is_relative_to(site), core
    assert core.name == "_core.abi3.so", core
    plan = estop.plan_stop(estop.scenarios.lane_change(), 15.0, profile="friction_aware", mu=1.0)
    utilisation = round(plan.peak_friction_utilization, 2)
    assert utilisation == 0.44, utilisation
    values = {"STATE": 1, "ARMED": 1, "PLAN_READY": 1, "CAUSE": 2, "PLAN_SOURCE": 1}
    values |= {"DEADLINE_MISSES": 3, "BLOCKED": 4, "REPLANS": 5, "COUNTER": 6}
    status = estop.can.decode_status(estop.can.encode("EstopStatus", values))
    assert (status.state, status.cause, status.replans) == ("ACTIVE", "COMMAND_TIMEOUT", 5)
    dbc = estop.can.dbc_path()
    assert "EstopStatus" in dbc.read_text(), dbc
    print(
        f"{platform.machine()} CPython {platform.python_version()}: {core.name} from the "
        f"wheel, peak friction utilisation {utilisation}, EstopStatus round trip, DBC {dbc.name}"
    )


if __name__ == "__main__":
    main(sys.argv[1])

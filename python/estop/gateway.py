"""The gateway's supervisor (the decision logic of ``estop-gateway``), driven from Python.

:class:`Supervisor` is the very state machine the gateway binary runs (the
``estop-supervisor`` crate), configured by the same TOML; :mod:`estop.replay` drives it
through a recorded CAN log. Drive it as the gateway's shell does: feed every input with its
time (``handle_frame``, ``handle_local_trigger``, ``deliver_plan`` for a ``("plan", id)``
output), call ``handle_tick`` once the time reaches ``poll_timeout()``, and drain
``poll_output()`` after every call. Times are seconds, rounded to the microsecond (the
gateway's clock), and never decrease.
"""

from __future__ import annotations

from estop._core import Supervisor

__all__ = ["Supervisor"]

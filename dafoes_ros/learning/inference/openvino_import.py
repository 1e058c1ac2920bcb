"""OpenVINO, imported with its telemetry off.

``import openvino`` imports its model converter, which starts openvino-telemetry's sender
threads and, unless the user opted out, writes a client id under ``~/intel`` and sends usage
events over the network. Nothing here may reach the network at run time, so every import of
OpenVINO (and of NNCF, which sends through the same package) goes through :func:`import_openvino`,
which sets ``OPENVINO_TELEMETRY_OPTOUT=1`` first: the package's documented switch, under which it
sends nothing and writes nothing.
"""

from __future__ import annotations

import os
from types import ModuleType

TELEMETRY_OPT_OUT = ('OPENVINO_TELEMETRY_OPTOUT', '1')


def import_openvino() -> ModuleType:
    """``openvino``, its telemetry off (for this process and the processes it starts)."""
    name, value = TELEMETRY_OPT_OUT
    os.environ[name] = value
    import openvino

    return openvino

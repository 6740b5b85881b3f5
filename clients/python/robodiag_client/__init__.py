"""robodiag's verdicts and health from the daemon's shared memory, as Python objects.

On the iceoryx2 Python bindings (the version the daemon is built with, 0.10): the client opens the
daemon's services (`<prefix>robodiag/verdicts`, `<prefix>robodiag/health`) in robodiag's runtime
directory with the daemon's own settings, and decodes each sample from the wire layout of
crates/edge-daemon/src/wire.rs (:mod:`robodiag_client.wire`); a sample of another layout version is
refused with :class:`WireVersionError`.

    from robodiag_client import Client

    with Client(prefix="") as c:
        for v in c.verdicts(timeout=10.0):
            print(v.sensor, v.window, v.class_name, v.belief, v.alarm)
"""

from .client import Client, Health, Verdict, runtime_dir
from .wire import WIRE_VERSION, WireVersionError

__all__ = ["Client", "Health", "Verdict", "WIRE_VERSION", "WireVersionError", "runtime_dir"]

"""Transports that carry topics between processes (optional; the in-process executor is the default).

`hjreach.rta.transport.zenoh`: the advanced controller runs in another process and publishes
*proposals* over Zenoh; the RTA process (DM, SC and plant interface) forwards a proposal to the
actuator topic only while the output-enable map allows that AC, after the topic's contract::

    from hjreach.rta.transport import ZenohLink, ZenohRTA, serve_ac

    # RTA process                                   # AC process
    link = ZenohLink.loopback(7447, listen=True)    serve_ac(eager, module="cart",
    trace = ZenohRTA(system, remote=["cart"],                link=ZenohLink.loopback(7447))
                     link=link, plant=plant).run(10.0)

Importing this package never imports `zenoh` (PyPI `eclipse-zenoh`, the `transport` extra); the
first session that is opened does, and says how to install it when it is missing.
"""

from __future__ import annotations

from hjreach.rta.transport.zenoh import ACLink as ACLink
from hjreach.rta.transport.zenoh import ACSilentError as ACSilentError
from hjreach.rta.transport.zenoh import ProposalError as ProposalError
from hjreach.rta.transport.zenoh import RemoteAC as RemoteAC
from hjreach.rta.transport.zenoh import TransportError as TransportError
from hjreach.rta.transport.zenoh import ZenohLink as ZenohLink
from hjreach.rta.transport.zenoh import ZenohRTA as ZenohRTA
from hjreach.rta.transport.zenoh import free_port as free_port
from hjreach.rta.transport.zenoh import serve_ac as serve_ac

__all__ = [
    "ACLink",
    "ACSilentError",
    "ProposalError",
    "RemoteAC",
    "TransportError",
    "ZenohLink",
    "ZenohRTA",
    "free_port",
    "serve_ac",
]

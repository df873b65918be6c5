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


def __getattr__(name: str):
    # resolved on first use, so `python -m hjreach.rta.transport.zenoh` runs the module only once
    if name in __all__:
        from hjreach.rta.transport import zenoh

        return getattr(zenoh, name)
    raise AttributeError(f"module 'hjreach.rta.transport' has no attribute {name!r}")

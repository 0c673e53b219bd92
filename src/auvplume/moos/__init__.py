"""Wire-compatible MOOS for auvplume, with pymoos' API: ``from auvplume import moos as pymoos``.

The module gives pymoos 2021.1's names: ``comms``, ``moos_msg``, ``moos_msg_list``, ``time()``,
``local_time()``, ``set_moos_timewarp()``, ``get_moos_timewarp()``, ``is_little_end_in()`` and
the class hierarchy (``base_async_comms``...). By default they come from the embedded client
(``auvplume.moos.client``, ``backend == "embedded"``). With ``AUVPLUME_MOOS=pymoos`` in the
environment and the real pymoos importable, they are the real module's (``backend == "pymoos"``);
if pymoos cannot be imported a warning is printed and the embedded client is used.

Extensions of the embedded client (``make_message``, ``comms.unregister``,
``comms.server_request``...) are described in ``auvplume.moos.client``; code that must also run
on the real pymoos should check ``backend`` before using them.
"""
from __future__ import annotations

import os
import sys

_PYMOOS_NAMES = (
    "comms", "moos_msg", "moos_msg_list", "base_async_comms", "base_sync_comms",
    "base_comms_object", "time", "local_time", "set_moos_timewarp", "get_moos_timewarp",
    "is_little_end_in",
)
_OPTIONAL_PYMOOS_NAMES = ("moos_comms_status", "moos_comms_status_list", "pyMOOSException")


def _load_real_pymoos():
    try:
        import pymoos as real
    except ImportError as e:
        print(f"auvplume.moos: AUVPLUME_MOOS=pymoos but pymoos cannot be imported ({e}); "
              "using the embedded MOOS client", file=sys.stderr)
        return None
    return real


_real = _load_real_pymoos() if os.environ.get("AUVPLUME_MOOS", "").strip().lower() == "pymoos" else None

if _real is not None:
    backend = "pymoos"
    for _name in _PYMOOS_NAMES + _OPTIONAL_PYMOOS_NAMES:
        if hasattr(_real, _name):
            globals()[_name] = getattr(_real, _name)
    del _name
else:
    backend = "embedded"
    from .client import (  # noqa: F401  (re-exported API)
        base_async_comms,
        base_comms_object,
        base_sync_comms,
        comms,
        get_moos_timewarp,
        is_little_end_in,
        local_time,
        make_message,
        moos_msg,
        moos_msg_list,
        pyMOOSException,
        set_moos_timewarp,
        time,
    )

__all__ = [name for name in _PYMOOS_NAMES + _OPTIONAL_PYMOOS_NAMES if name in globals()] + ["backend"]

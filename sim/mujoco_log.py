"""MuJoCo's warnings go to Python logging, never to ``MUJOCO_LOG.TXT`` in the working folder.

MuJoCo writes its warnings (a NaN in an XML file, a compiler note) to a log file in the
current folder unless a handler is set. :func:`route_mujoco_warnings` sets one, once per
process, that logs them under ``mujoco`` at INFO level (the CLI shows them with -v; the
harness reports what is wrong with an input in its own words).
"""

from __future__ import annotations

import logging

import mujoco

log = logging.getLogger("mujoco")
_ROUTED = False


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to the ``mujoco`` logger (idempotent)."""
    global _ROUTED
    if not _ROUTED:
        mujoco.set_mju_user_warning(lambda message: log.info("%s", message.strip()))
        _ROUTED = True

"""Keep torch from loading triton in the harness's processes (CPU training only).

torch probes for triton, a GPU kernel compiler, when an optimizer is built (through
``torch._dynamo``), and PyPI's torch wheels install it. Its bundled LLVM crashes the process
(a segmentation fault) when another LLVM is already loaded: Mesa's, which an EGL render of
the mechanism brings in. The harness trains on the CPU and never compiles kernels, so before
torch is first used it marks triton as absent (``sys.modules["triton"] = None``: importing it
then fails and torch carries on without it). A process that imported triton already keeps it.
"""

from __future__ import annotations

import sys


def keep_triton_out() -> None:
    """Mark triton as not installed for this process unless it is loaded already."""
    sys.modules.setdefault("triton", None)  # type: ignore[arg-type]

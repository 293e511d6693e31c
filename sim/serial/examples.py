"""Robots nobody here wrote: example-robot-data's URDFs (the optional ``robots`` extra).

``pip install 'posecal[robots]'`` installs PyPI's ``example-robot-data`` (UR3/5/10, Panda,
Kinova, ...), which ships URDF files without a Python loader, under
``cmeel.prefix/share/example-robot-data/robots/`` in site-packages.
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

#: name -> (file under the robots folder, base frame, tool frame)
EXAMPLES: dict[str, tuple[str, str, str]] = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "base_link", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "base_link", "tool0"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp"),
}


def robots_folder() -> Path:
    """The installed example-robot-data ``robots`` folder.

    Raises
    ------
    FileNotFoundError
        The package is not installed (the message says how to install it).
    """
    for key in ("purelib", "platlib"):
        folder = Path(sysconfig.get_paths()[key]) / "cmeel.prefix/share/example-robot-data/robots"
        if folder.is_dir():
            return folder
    raise FileNotFoundError("example-robot-data is not installed; pip install "
                            "'posecal[robots]' (or example-robot-data)")


def example_robot(name: str) -> tuple[Path, str, str]:
    """``(URDF path, base frame, tool frame)`` of a named example robot (:data:`EXAMPLES`)."""
    if name not in EXAMPLES:
        raise ValueError(f"unknown example robot {name!r}; choose one of {sorted(EXAMPLES)}")
    relative, base, tool = EXAMPLES[name]
    return robots_folder() / relative, base, tool


def resolve_robot(robot: str, base: str | None = None, tool: str | None = None,
                  ) -> tuple[str, str, str]:
    """``(file, base frame, tool frame)`` of a robot argument: an example name or a file.

    An example name (:data:`EXAMPLES`: ``ur3``, ``ur5``, ``ur10``, ``panda``) always means
    that robot, even when a folder or file of that name exists in the working folder (a
    Monte-Carlo run ``--out ur10`` makes one); to load a local file give its path with its
    extension (``./ur10.urdf``). Frames given override the example's.

    Raises
    ------
    FileNotFoundError
        An example name while example-robot-data is not installed.
    ValueError
        A file without ``base`` and ``tool``.
    """
    if robot in EXAMPLES:
        path, default_base, default_tool = example_robot(robot)
        return str(path), base or default_base, tool or default_tool
    if not base or not tool:
        raise ValueError(f"robot {robot!r} needs base= and tool= frames (link names in URDF, "
                         f"body or site names in MJCF), or one of the example names "
                         f"{sorted(EXAMPLES)}")
    return str(robot), base, tool


if __name__ == "__main__":         # python -m sim.serial.examples ur10: print the path
    import sys

    path, base, tool = example_robot(sys.argv[1] if len(sys.argv) > 1 else "ur10")
    print(f"{path} --base {base} --tool {tool}")

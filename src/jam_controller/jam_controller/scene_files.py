"""Where a user names a scene: a path to a parameter file, or the name of an installed scene.

Scenes are installed to ``share/jam_controller/config/scenes/<name>.yaml`` (setup.py) and found
through the ament index, as ``ros2 launch`` and ``ros2 run`` find packages: the first prefix of
``AMENT_PREFIX_PATH`` that has the package's marker. The source tree's ``config/scenes`` is the
same folder (``config`` links to ``src/jam_controller/config``). Nodes keep taking a path with
``--params-file``; the demo, the ``target`` tool and the launch file take either.
"""

from __future__ import annotations

import os
from pathlib import Path

from .processes import package_prefix

__all__ = ["SceneNotFound", "installed_scenes", "resolve_scene", "share_directory"]

PACKAGE = "jam_controller"
SCENES_SUBDIR = Path("config") / "scenes"


class SceneNotFound(LookupError):
    """Neither a scene file nor the name of an installed scene; the message says what exists."""


def share_directory(package: str = PACKAGE) -> Path:
    """``<prefix>/share/<package>`` of the package's prefix in the ament index."""
    try:
        return package_prefix(package) / "share" / package
    except LookupError as exc:
        raise SceneNotFound(f"{exc} (source the workspace's install/setup.bash or env.sh)") from None


def installed_scenes() -> dict[str, Path]:
    """Scene name -> installed parameter file."""
    folder = share_directory() / SCENES_SUBDIR
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def resolve_scene(scene: str | os.PathLike) -> Path:
    """The parameter file of ``scene``: an existing file as given, else an installed scene's name
    (``arm`` or ``arm.yaml``). Raises SceneNotFound naming the installed scenes."""
    text = os.fspath(scene).strip()
    if not text:
        raise SceneNotFound("empty scene name")
    path = Path(text).expanduser()
    if path.is_file():
        return path.resolve()
    if os.sep in text or (os.altsep and os.altsep in text):
        raise SceneNotFound(f"scene file {text!r} does not exist")
    name = text[:-5] if text.endswith(".yaml") else text
    scenes = installed_scenes()
    if name in scenes:
        return scenes[name]
    raise SceneNotFound(f"no scene named {name!r}: not a file, and the installed scenes "
                        f"({share_directory() / SCENES_SUBDIR}) are {sorted(scenes)}")

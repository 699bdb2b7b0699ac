"""ROS package lookup without ROS: ``$(find pkg)`` in xacro files and ``package://pkg/...`` URIs.

A ROS description names files by package: xacro's ``$(find pkg)`` is the package's folder, and
``package://pkg/meshes/wheel.stl`` a file inside it. :class:`PackageIndex` finds packages the
way ROS does, without a ROS installation, in this order (the first package of a name wins):

1. the folders given (``package_dirs=``, ``--package-dir``), each searched recursively for
   ``package.xml`` files (a folder holding one is a package, named by its ``<name>``
   element; its subfolders are not searched further, and folders holding a
   ``CATKIN_IGNORE``, ``COLCON_IGNORE`` or ``AMENT_IGNORE`` file, or whose name starts with a dot,
   are skipped);
2. the folders of ``ROS_PACKAGE_PATH`` (ROS 1), searched the same way;
3. the install prefixes of ``AMENT_PREFIX_PATH`` (ROS 2): a package ``pkg`` is there when
   ``<prefix>/share/ament_index/resource_index/packages/pkg`` exists, in ``<prefix>/share/pkg``.

:func:`xacro_find` makes the xacro package use an index for ``$(find pkg)`` while a file is
expanded (it would otherwise need ``ament_index_python`` or ``rospkg``).
"""

from __future__ import annotations

import contextlib
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

from .errors import PackageNotFound

__all__ = ["PackageIndex", "PackageNotFound", "xacro_find", "enclosing_package", "IGNORE_MARKERS"]

#: Files whose presence makes a folder invisible to the search (as for catkin, colcon and ament).
IGNORE_MARKERS = ("CATKIN_IGNORE", "COLCON_IGNORE", "AMENT_IGNORE")


def _package_name(folder: Path) -> str:
    """The ``<name>`` of ``folder/package.xml``, or the folder's name when the file has none."""
    try:
        name = ET.parse(folder / "package.xml").getroot().findtext("name")
    except (ET.ParseError, OSError):
        name = None
    return name.strip() if name and name.strip() else folder.name


def _crawl(root: Path) -> Iterator[tuple[str, Path]]:
    """``(name, folder)`` of every package under ``root`` (see the module's docstring). Links are
    followed, each real folder once: a link back up the tree does not make the walk endless."""
    crawled: set[str] = set()
    for here, dirs, files in os.walk(root, followlinks=True):
        real = os.path.realpath(here)
        if real in crawled:
            dirs[:] = []
            continue
        crawled.add(real)
        if any(marker in files for marker in IGNORE_MARKERS):
            dirs[:] = []
            continue
        if "package.xml" in files:
            dirs[:] = []
            yield _package_name(Path(here)), Path(here)
            continue
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))


def enclosing_package(path: Path) -> Path | None:
    """The folder of the package that holds ``path`` (the nearest ``package.xml`` above it), if any."""
    for folder in Path(path).resolve().parents:
        if (folder / "package.xml").is_file():
            return folder
    return None


class PackageIndex:
    """Where the ROS packages of a description are (see the module's docstring).

    Args:
        package_dirs: Folders searched recursively for ``package.xml``, first.
        environ: The environment whose ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH`` are read
            (default ``os.environ``).

    Attributes:
        package_dirs: The folders given.
        ros_package_path: The folders of ``ROS_PACKAGE_PATH``.
        ament_prefixes: The prefixes of ``AMENT_PREFIX_PATH``.
    """

    def __init__(self, package_dirs: Sequence[str | Path] = (), environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self.package_dirs = tuple(dict.fromkeys(str(d) for d in package_dirs))  # each once, in order
        self.ros_package_path = tuple(p for p in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p)
        self.ament_prefixes = tuple(p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p)
        self._found: dict[str, Path] | None = None

    def packages(self) -> dict[str, Path]:
        """``{name: folder}`` of every package found (searched once, then kept)."""
        if self._found is None:
            found: dict[str, Path] = {}
            for root in (*self.package_dirs, *self.ros_package_path):
                if os.path.isdir(root):  # absolute folders: xacro resolves its includes from the including file
                    for name, folder in _crawl(Path(root).resolve()):
                        found.setdefault(name, folder)
            for prefix in self.ament_prefixes:
                share = Path(prefix).resolve() / "share"
                marker = share / "ament_index" / "resource_index" / "packages"
                if marker.is_dir():
                    for entry in sorted(marker.iterdir()):
                        if (share / entry.name).is_dir():
                            found.setdefault(entry.name, share / entry.name)
            self._found = found
        return self._found

    def where_looked(self) -> str:
        """The places searched, in words (for error messages)."""
        given = ", ".join(self.package_dirs) if self.package_dirs else "none given"
        ros = os.pathsep.join(self.ros_package_path) if self.ros_package_path else "unset"
        ament = os.pathsep.join(self.ament_prefixes) if self.ament_prefixes else "unset"
        return f"package folders ({given}), ROS_PACKAGE_PATH ({ros}), AMENT_PREFIX_PATH ({ament})"

    def find(self, name: str, needed_by: str = "") -> Path:
        """The folder of package ``name``.

        Raises:
            PackageNotFound: no such package in the places searched (the message lists them).
        """
        folder = self.packages().get(name)
        if folder is None:
            raise PackageNotFound(name, self.where_looked(), needed_by, sorted(self.packages()))
        return folder

    def resolve(self, uri: str) -> Path | None:
        """The file a ``package://pkg/rest`` URI names, or ``None`` when ``pkg`` is not found here."""
        if not uri.startswith("package://"):
            return None
        name, _, rest = uri[len("package://"):].partition("/")
        folder = self.packages().get(name)
        return folder / rest if folder is not None else None


@contextlib.contextmanager
def xacro_find(index: PackageIndex, origin: str) -> Iterator[None]:
    """Within the block, xacro's ``$(find pkg)`` is ``index.find(pkg)`` (``origin``: the file, for messages)."""
    from xacro import substitution_args

    previous = substitution_args._eval_find

    def find(pkg: str) -> str:
        return str(index.find(pkg, needed_by=f"$(find {pkg}) in {origin}"))

    substitution_args._eval_find = find
    try:
        yield
    finally:
        substitution_args._eval_find = previous

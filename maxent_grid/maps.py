"""Built-in maps shipped in ``assets/maps`` and a loader for map files.

``load_map(spec)`` accepts a built-in name (see :func:`list_maps`), a path to a text map, or
a path to a PNG map, and returns a :class:`~maxent_grid.GridWorld`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from ._io import check_input_path
from .grid import GridWorld

__all__ = ["MapInfo", "list_maps", "load_map", "DEFAULT_MAP"]

#: The map the CLI renders when none is named.
DEFAULT_MAP = "campus"


@dataclass(frozen=True)
class MapInfo:
    """A built-in map: its name, file, description and terrain names."""

    name: str
    file: str
    description: str
    terrain_names: dict[str, str]


def _maps_dir():
    return resources.files("maxent_grid.assets").joinpath("maps")


def list_maps() -> list[MapInfo]:
    """The built-in maps, in the order of ``assets/maps/index.json``."""
    index = json.loads(_maps_dir().joinpath("index.json").read_text(encoding="utf-8"))
    return [
        MapInfo(name, entry["file"], entry["description"], dict(entry.get("terrain_names", {})))
        for name, entry in index.items()
    ]


#: The keywords of :meth:`GridWorld.from_text` (and of ``from_cells``) after the map.
_MAP_OPTIONS = ("connectivity", "slip", "cut_corners", "terrain_names", "name")


def _check_map_options(caller: str, options: Mapping[str, Any], *, image: bool = False) -> None:
    """A TypeError naming ``caller`` for a keyword that the map builders do not take
    (``_MAP_OPTIONS``, and ``palette`` for a PNG map), before anything is read."""
    allowed = _MAP_OPTIONS + (("palette",) if image else ())
    unknown = [key for key in options if key not in allowed]
    if unknown:
        raise TypeError(
            f"{caller}() got an unexpected keyword argument {unknown[0]!r}; the map options "
            f"are {', '.join(allowed)}."
        )


def load_map(spec: str | Path = DEFAULT_MAP, **options: Any) -> GridWorld:
    """Load a built-in map by name, or a text / PNG map from a file.

    Parameters
    ----------
    spec : str or Path, default ``"campus"``
        A built-in name (:func:`list_maps`), or a path ending in ``.png`` (read with
        :meth:`GridWorld.from_image`) or any other path (read as a text map).
    **options
        Passed to :meth:`GridWorld.from_text` / :meth:`GridWorld.from_image`
        (``connectivity``, ``slip``, ``cut_corners``, ``terrain_names``, ``name``), for a
        built-in map as for a file.  A built-in map's own terrain names are kept unless
        ``terrain_names`` renames them (``None`` keeps them all), and its ``name`` is the
        built-in name unless ``name`` is given; a file's is the file's stem.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> mg.load_map("classroom").shape
    (7, 7)
    """
    if not isinstance(spec, str | Path):
        raise TypeError(f"map must be a name or a path, got {type(spec).__name__}.")
    infos = {info.name: info for info in list_maps()}
    built_in = infos.get(spec) if isinstance(spec, str) else None
    image = (built_in.file if built_in else str(spec)).lower().endswith(".png")
    _check_map_options("load_map", options, image=image)
    if built_in is not None:
        info = built_in
        extra = options.pop("terrain_names", None)
        if extra is None:
            names = dict(info.terrain_names)
        elif isinstance(extra, Mapping):
            names = {**info.terrain_names, **extra}
        else:  # GridWorld.from_cells names the type
            names = extra
        options.setdefault("name", info.name)
        resource = _maps_dir().joinpath(info.file)
        with resources.as_file(resource) as path:
            if info.file.endswith(".png"):
                return GridWorld.from_image(path, terrain_names=names, **options)
            return GridWorld.from_text(
                path.read_text(encoding="utf-8"), terrain_names=names, **options
            )
    path, kind = check_input_path(spec, "map")  # no null byte; a name the system can look up
    if kind != "file":
        raise ValueError(
            f"unknown map {str(spec)!r}: not a built-in map ({', '.join(infos)}) and not a file."
        )
    if path.suffix.lower() == ".png":
        return GridWorld.from_image(path, **options)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"map file {str(path)!r} is not a UTF-8 text map.") from None
    options.setdefault("name", path.stem)
    return GridWorld.from_text(text, **options)

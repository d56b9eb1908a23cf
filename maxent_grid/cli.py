"""The ``maxent-grid`` command line (also ``python -m maxent_grid``).

Subcommands
-----------
``render``
    Solve the MaxEnt (softmin) planning problem on a map and draw its expected visitation
    ``sum_t D_t(s)`` (``expected_visitation(...).states``) to a PNG, SVG or PDF file.
``maps``
    List the built-in maps with their sizes and descriptions.

``fit``
    Learn a cost from a demonstration set (linear MaxEnt, MaxEnt-LEARCH or max-margin) and
    write it as JSON with the fit's history, plus a learning-curve image (``--curve PATH``,
    default ``OUT`` with the suffix ``.curve.png``: see :func:`curve_path`).
``score``
    Anomaly scores (exact log-likelihood and the min-cost approximation) of a demonstration
    set under a cost, most anomalous first, as CSV.
``sample``
    Draw trajectories from the MaxEnt model of a cost into a demonstration file.

Each subcommand is one :class:`Subcommand` entry in :data:`SUBCOMMANDS` (its arguments and
its ``run`` function).

Errors
------
Mistakes in the input (an unknown map, a malformed map file, a bad cell ``R,C`` or a wall
cell, an unknown cost name, an unsupported output extension, a missing or read-only output
directory, a bad option value) print one line ``maxent-grid: error: ...`` to stderr and exit
with status 2, without a traceback and without writing an output file.  Output files are
written atomically (temporary file, then rename) and reproducibly (the same command gives the
same bytes).  A standard output that is closed (``>&-``) or full (``>/dev/full``) is reported
the same way (one line, status 2; files already written stay complete); a pipe whose reader
has gone (``| head -1``) ends quietly with status 141.  Ctrl-C stops a command with one line
``maxent-grid: interrupted`` and status 130, leaving no partial file.  A solve of at least
:data:`LONG_SOLVE_WORK` state-action-steps says so on stderr when stderr is a terminal.

``render`` defaults
-------------------
* cost: ``step_length=1`` plus ``0.5`` for every non-free terrain class (``--cost`` or
  ``--weights`` replace it; unnamed features get weight 0);
* horizon: twice the number of moves the farthest start state needs to reach a goal (when
  the dynamics are deterministic, so that the goal can be reached with certainty), else
  ``2 * (n_rows + n_cols)`` actions;
* temperature: 1;
* goal: when the dynamics are deterministic (``--slip 0``) and every start state can reach a
  goal within the horizon, the goal is *enforced*: a terminal cost of ``+inf`` on every
  non-goal state, so only paths that end at a goal count.  Otherwise (slipping dynamics,
  where no path reaches the goal with certainty, or a goal too far away) the plain finite
  horizon is used: paths that reach the goal end there, the others stop after the horizon.
  The summary line says which.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

PROG = "maxent-grid"
#: Exit status of a user error (as argparse uses).
EXIT_USAGE = 2
#: Exit status when stdout is a pipe whose reader has gone (as after SIGPIPE: 128 + 13).
EXIT_BROKEN_PIPE = 141
#: Exit status after Ctrl-C (as after SIGINT: 128 + 2).
EXIT_INTERRUPTED = 130
#: A solve of at least this many state-action-steps (``n_states * n_actions * horizon``)
#: says so on a terminal's stderr before it starts: at a few nanoseconds per
#: state-action-step it takes half a minute or more (``render terrain-512 --horizon
#: 100000``, 9.2e10 of them, takes minutes).
LONG_SOLVE_WORK = 2**33
#: Default ``render`` cost: weight of ``step_length`` and of each non-free terrain class.
DEFAULT_STEP_COST = 1.0
DEFAULT_TERRAIN_COST = 0.5
#: Default resolution of ``render`` output.
DEFAULT_DPI = 150.0
#: ``render --policy`` draws at most about this many arrows along the longer side of the map.
MAX_ARROWS_PER_SIDE = 48
#: Colour of the demonstration paths ``render --demos`` draws over the heatmap.
DEMO_COLOR = "tab:red"

__all__ = ["main", "build_parser", "CLIError", "Subcommand", "SUBCOMMANDS"]


class CLIError(Exception):
    """A user error: reported as one ``maxent-grid: error: ...`` line, exit status 2."""


#: argparse's message for an option whose value is missing (or was taken for an option).
_EXPECTED_ONE = re.compile(r"^argument (\S+): expected one argument$")


def _looks_negative(token: str) -> bool:
    """Whether ``token`` reads as a negative value (``-3,4``, ``-1,-1``, ``-.5``), which
    argparse takes for an option when it follows an option after a space."""
    return token.startswith("-") and (token[1:2].isdigit() or token[1:2] == ".")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors become :class:`CLIError` (one line, no usage),
    whose help and version text fail loudly on a closed or full stdout (argparse ignores
    the error and exits 0), and which explains a negative value after a space."""

    _arg_strings: list[str] | None = None

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self._arg_strings = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CLIError(message + self._negative_value_hint(message))

    def _negative_value_hint(self, message: str) -> str:
        """``" (a value starting with '-' must be given as --figsize=-3,4)"`` when the
        option of an "expected one argument" error is followed by a negative value."""
        match = _EXPECTED_ONE.match(message)
        tokens = self._arg_strings or []
        if match is None:
            return ""
        names = match.group(1).split("/")
        # argparse stops at the first occurrence of the option without a value: the one
        # followed by a word that starts with '-' (a negative number, or a value such as
        # '-x.png') and is no option of this parser
        for option, value in zip(tokens, tokens[1:], strict=False):
            abbreviated = (
                len(option) > 2 and option[:2] == "--" and any(n.startswith(option) for n in names)
            )
            if (
                (option in names or abbreviated)
                and value.startswith("-")
                and (_looks_negative(value) or not self._is_option(value))
            ):
                if option.startswith("--"):
                    spelled = f"{option}={value}"
                else:  # '-o=-x' would give '=-x': the long name, or the value attached
                    long = [n for n in names if n.startswith("--")]
                    spelled = f"{long[0]}={value}" if long else f"{option}{value}"
                return f" (a value starting with '-' must be given as {spelled})"
        return ""

    def _is_option(self, token: str) -> bool:
        """Whether ``token`` names one of this parser's options (or abbreviates one)."""
        name = token.split("=", 1)[0]
        known = self._option_string_actions
        return name in known or (
            name.startswith("--") and any(k.startswith(name) for k in known if k[:2] == "--")
        )

    def _print_message(self, message: str, file: Any = None) -> None:
        if not message:
            return
        if file is None or file is sys.stdout:  # help, usage, version
            _write_stdout(message)
        else:
            file.write(message)


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _plural(count: int, word: str, plural: str | None = None) -> str:
    """``"1 state"``, ``"2 states"``: ``count`` and ``word`` in the right number."""
    return f"{count} {word if count == 1 else plural or word + 's'}"


def _article(word: str) -> str:
    """``"an int"``, ``"a list"``: ``word`` after its indefinite article."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def _is_file(text: str) -> bool:
    """``Path(text).is_file()``, False where the system cannot look the name up (a name
    longer than 255 bytes, a directory on the way that may not be searched)."""
    try:
        return Path(text).is_file()
    except (OSError, ValueError):
        return False


def _is_dir(text: str) -> bool:
    """``Path(text).is_dir()``, False where the system cannot look the name up."""
    try:
        return Path(text).is_dir()
    except (OSError, ValueError):
        return False


def _resolved(text: str | os.PathLike[str]) -> Path:
    """``Path(text).resolve()``, or the absolute path where that fails (a symlink loop)."""
    try:
        return Path(text).resolve()
    except (OSError, RuntimeError, ValueError):
        return Path(os.path.abspath(text))


# ---------------------------------------------------------------- standard output
class _StdoutError(CLIError):
    """Standard output is closed or cannot be written (a full disk, ``>/dev/full``)."""


def _stdout_error(error: OSError | None) -> _StdoutError:
    if error is None:
        return _StdoutError(
            "cannot write to standard output: it is closed (was it redirected with >&-?); "
            "redirect it to a file or to /dev/null instead"
        )
    reason = _one_line(error.strerror or str(error))
    return _StdoutError(f"cannot write to standard output: {reason}")


def _on_stdout(method: str, *args: Any) -> None:
    """Call ``sys.stdout.<method>(*args)``; a closed or failing stdout is a
    :class:`_StdoutError` (a pipe whose reader has gone stays a :class:`BrokenPipeError`)."""
    stream = sys.stdout
    if stream is None:
        raise _stdout_error(None)
    try:
        getattr(stream, method)(*args)
    except BrokenPipeError:
        raise
    except OSError as error:
        raise _stdout_error(error) from None
    except ValueError:  # "I/O operation on closed file"
        raise _stdout_error(None) from None


def _write_stdout(text: str) -> None:
    """Write ``text`` to stdout (see :func:`_on_stdout`)."""
    _on_stdout("write", text)


def _say(line: str) -> None:
    """Print one line to stdout (see :func:`_write_stdout`)."""
    _write_stdout(line + "\n")


def _flush_stdout() -> None:
    """Flush stdout, so that a closed, full or broken stdout shows here and not at
    interpreter exit (see :func:`_on_stdout`)."""
    _on_stdout("flush")


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush of what is still
    buffered does not fail (and print) again."""
    try:
        fileno = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # closed, or not a real file
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fileno)
    os.close(devnull)


def _cannot_write(path: str | os.PathLike[str], error: OSError) -> CLIError:
    """``cannot write '<path>': <reason>``, the one wording of every failed output file
    (``error.filename`` when set: the file of several that failed)."""
    where = error.filename or path
    reason = _one_line(error.strerror or str(error))
    return CLIError(f"cannot write {str(where)!r}: {reason}")


# ------------------------------------------------------------------ argument types
def _cell(text: str) -> tuple[int, int]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        row, col = (int(part.strip()) for part in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid cell {text!r}: expected R,C with integer row and column, e.g. 1,1"
        ) from None
    return row, col


def _integer_at_least(text: str, minimum: int, note: str = "") -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid integer {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}{note}")
    return value


def _positive_int(text: str) -> int:
    return _integer_at_least(text, 1)


#: Largest ``--horizon`` and ``-n`` the CLI takes: beyond them a pass or a sample does not
#: fit in memory (or time) on a laptop, and numpy's own error named neither option.
MAX_HORIZON = 100_000
MAX_TRAJECTORIES = 1_000_000


def _bounded_int(maximum: int):
    def parse(text: str) -> int:
        value = _integer_at_least(text, 1)
        if value > maximum:
            raise argparse.ArgumentTypeError(f"{value} must be <= {maximum}")
        return value

    return parse


def _distinct_output(output: Path, *inputs: str | None) -> None:
    """Refuse an output path that is one of the command's input files (it would be
    replaced by the output)."""
    target = _resolved(output)
    for name in inputs:
        if name is not None and _resolved(name) == target:
            raise CLIError(f"output {str(output)!r} is also an input file; choose another path")


def _output_path(text: str, suffixes: Sequence[str], option: str = "-o") -> Path:
    """``check_output_path`` with a directory named as such (``-o adir/`` used to be
    reported as an 'unsupported extension' of ``''``), any problem a :class:`CLIError`."""
    from ._io import check_output_path

    if text.endswith(("/", os.sep)) or _is_dir(text):
        example = "out." + ("png" if "png" in suffixes else sorted(suffixes)[0])
        raise CLIError(
            f"{option}: {text!r} is a directory; give a file name, e.g. "
            f"{str(Path(text) / example)!r}"
        )
    try:
        return check_output_path(text, suffixes, name=option)
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None


def _seed(text: str) -> int:
    return _integer_at_least(text, 0, " (a numpy seed)")


def _real(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return value


def _positive_real(text: str) -> float:
    value = _real(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


#: Ranges of ``render --dpi``, of each side of ``--figsize`` (inches) and of each side of
#: the image (pixels).  Below 10 dpi FreeType cannot size the fonts; below 2 inches the
#: title and colour bar do not fit; 16384 pixels a side is already a 1 GiB canvas.
DPI_RANGE = (10.0, 2400.0)
FIGSIZE_RANGE = (2.0, 100.0)
MAX_PIXELS_PER_SIDE = 16384


def _dpi(text: str) -> float:
    value = _real(text)
    low, high = DPI_RANGE
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"{text!r} must be between {low:g} and {high:g}")
    return value


def _figsize(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(
            f"invalid size {text!r}: expected W,H in inches, e.g. 12.8,7.2"
        )
    width, height = (_positive_real(part.strip()) for part in parts)
    low, high = FIGSIZE_RANGE
    if not (low <= width <= high and low <= height <= high):
        raise argparse.ArgumentTypeError(
            f"invalid size {text!r}: each side must be between {low:g} and {high:g} inches"
        )
    return width, height


def _render_axes(grid: Any, figsize: tuple[float, float] | None, dpi: float) -> Any:
    """The axes ``render`` draws on (``plot.new_axes``), after checking the size of the
    map's default figure with :func:`_check_image_size` (a ``CLIError``) when no
    ``--figsize`` is given (:func:`run_render` checks a given one before loading the map):
    call it before solving."""
    from . import plot

    try:  # (a Figure allocates no pixels until it is drawn)
        ax = plot.new_axes(grid, figsize=figsize, dpi=dpi)
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None
    if figsize is None:
        _check_image_size(ax.figure.get_size_inches(), dpi, default=True)
    return ax


def _check_image_size(figsize: Any, dpi: float, default: bool = False) -> None:
    """Refuse an image beyond :data:`MAX_PIXELS_PER_SIDE` pixels a side (a ``CLIError``).

    Parameters
    ----------
    figsize : (float, float)
        Width and height in inches.
    dpi : float
        The ``--dpi``.
    default : bool, default False
        Whether ``figsize`` is the map's default size (no ``--figsize`` was given): the
        message then names the default and the largest ``--dpi`` it allows.
    """
    width, height = (round(float(v) * dpi) for v in figsize)
    if max(width, height) <= MAX_PIXELS_PER_SIDE:
        return
    if not default:
        raise CLIError(
            f"the image would be {width} x {height} pixels; --figsize times --dpi must stay "
            f"within {MAX_PIXELS_PER_SIDE} pixels a side"
        )
    inches = ",".join(f"{float(v):g}" for v in figsize)
    largest = math.floor(MAX_PIXELS_PER_SIDE / max(float(v) for v in figsize))
    raise CLIError(
        f"the image would be {width} x {height} pixels (--dpi {dpi:g} times this map's "
        f"default figure size {inches} inches); it must stay within {MAX_PIXELS_PER_SIDE} "
        f"pixels a side: use --dpi {largest} or less, or a smaller --figsize"
    )


# ------------------------------------------------------------------------ costs
def parse_cost_spec(spec: str) -> dict[str, float]:
    """Parse ``"water=5,grass=2,step_length=1"`` into ``{name: weight}``.

    Raises :class:`CLIError` for an item without ``=``, a non-numeric or non-finite weight,
    or a repeated name.
    """
    weights: dict[str, float] = {}
    for item in spec.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise CLIError(f"--cost: malformed item {item!r}; expected NAME=VALUE, e.g. water=5")
        try:
            weight = float(value)
        except ValueError:
            raise CLIError(
                f"--cost: weight of {name!r} is {value.strip()!r}, not a number"
            ) from None
        if not math.isfinite(weight):
            raise CLIError(f"--cost: weight of {name!r} must be finite, got {value.strip()!r}")
        if name in weights:
            raise CLIError(f"--cost: {name!r} is given twice")
        weights[name] = weight
    if not weights:
        raise CLIError("--cost: empty cost specification; expected NAME=VALUE,...")
    return weights


def _non_number(value: Any) -> str | None:
    """The first entry of a nested JSON list that is not a number (as JSON), or None.

    Booleans are not numbers here (``true`` is not a cost of 1), nor are strings.
    """
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            if not {type(v) for v in item} <= {int, float}:  # (a row of numbers: done)
                stack.extend(reversed(item))
        elif isinstance(item, bool) or not isinstance(item, int | float):
            return "an object" if isinstance(item, dict) else json.dumps(item)[:40]
    return None


def read_weights_file(path: str) -> dict[str, float] | list[float] | np.ndarray:
    """Read ``{"weights": {name: value}}``, ``{"weights": [v0, ...]}`` or ``{"cost": table}``.

    The last form (written by ``maxent-grid fit --method learch``) is a per-state or
    per-state-action cost table, returned as an array.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise CLIError(f"--weights: cannot read {path!r}: {reason}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise CLIError(
            f"--weights: {path!r} is not valid JSON ({error.msg} at line {error.lineno}, "
            f"column {error.colno})"
        ) from None
    except (ValueError, RecursionError) as error:  # an integer of > 4300 digits, deep nesting
        raise CLIError(f"--weights: {path!r} is not readable JSON ({error})") from None
    shape_hint = 'expected {"weights": {"name": value, ...}} or {"weights": [value, ...]}'
    if isinstance(data, dict) and "weights" not in data and "cost" in data:
        # JSON true/false and "1.5" are not costs (np.asarray would read them as 1.0, 1.5),
        # as they are not weights below
        bad = _non_number(data["cost"])
        if bad is not None:
            raise CLIError(f'--weights: "cost" in {path!r} holds {bad}, not a number')
        try:
            table = np.asarray(data["cost"], dtype=np.float64)
        except (TypeError, ValueError):
            raise CLIError(f'--weights: "cost" in {path!r} is not a numeric table') from None
        if table.ndim not in (1, 2) or np.isnan(table).any():
            raise CLIError(
                f'--weights: "cost" in {path!r} must be a (states,) or (states, actions) table'
            )
        return table
    if not isinstance(data, dict) or "weights" not in data:
        raise CLIError(f'--weights: {path!r} has no "weights" entry; {shape_hint}')
    weights = data["weights"]

    def number(value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CLIError(f"--weights: {where} is {value!r}, not a number")
        if not math.isfinite(value):
            raise CLIError(f"--weights: {where} must be finite, got {value!r}")
        return float(value)

    if isinstance(weights, dict):
        return {str(k): number(v, f"weight of {k!r}") for k, v in weights.items()}
    if isinstance(weights, list):
        return [number(v, f"weights[{i}]") for i, v in enumerate(weights)]
    kind = _article(type(weights).__name__)
    raise CLIError(f'--weights: "weights" in {path!r} is {kind}; {shape_hint}')


def default_weights(grid: Any) -> dict[str, float]:
    """The ``render`` default: ``step_length=1`` and ``0.5`` per non-free terrain class."""
    weights = {"step_length": DEFAULT_STEP_COST}
    for name in grid.terrain_names:
        if name != "free":
            weights[f"terrain:{name}"] = DEFAULT_TERRAIN_COST
    return weights


def cost_from_weights(grid: Any, weights: Any, option: str) -> np.ndarray:
    """The ``(S, A)`` cost of ``grid`` for weights (mapping or list) or a cost table."""
    if isinstance(weights, np.ndarray):
        if weights.shape not in ((grid.n_states,), (grid.n_states, grid.n_actions)):
            raise CLIError(
                f"{option}: the cost table has shape {weights.shape}, this map needs "
                f"({grid.n_states}, {grid.n_actions}) (was it learned on another map?)"
            )
        if weights.ndim == 1:
            weights = np.broadcast_to(weights[:, None], (grid.n_states, grid.n_actions))
        return np.array(weights)
    resolved = resolve_weights(grid, weights, option)
    try:
        return grid.cost({k: v for k, v in resolved.items() if k in grid.feature_names})
    except ValueError as error:
        raise CLIError(f"{option}: {_one_line(str(error))}") from None


def resolve_weights(
    grid: Any, weights: Mapping[str, float] | Sequence[float], option: str
) -> dict[str, float]:
    """Map user weights to ``{feature name: weight}`` of ``grid`` (terrain names allowed)."""
    names = list(grid.feature_names)
    if not isinstance(weights, Mapping):
        if len(weights) != len(names):
            raise CLIError(
                f"{option}: {_plural(len(weights), 'weight')} given, this map has "
                f"{_plural(len(names), 'feature')} ({', '.join(names)})"
            )
        return dict(zip(names, (float(w) for w in weights), strict=True))
    resolved = {}
    for key, value in weights.items():
        full = key if key in names else f"terrain:{key}"
        if full not in names:
            known = [n.removeprefix("terrain:") for n in names]
            raise CLIError(
                f"{option}: unknown cost name {key!r}; this map's names are {', '.join(known)}"
            )
        resolved[full] = float(value)
    return resolved


# ------------------------------------------------------------------- map editing
#: The first bytes of the image formats a student may hand over as a map, and their names.
IMAGE_SIGNATURES = (
    (b"\x89PNG\r\n\x1a\n", "PNG"),
    (b"\xff\xd8\xff", "JPEG"),
    (b"GIF87a", "GIF"),
    (b"GIF89a", "GIF"),
    (b"BM", "BMP"),
    (b"II*\x00", "TIFF"),
    (b"MM\x00*", "TIFF"),
)
#: Extensions of image files other than PNG (read as text maps, they fail to decode).
OTHER_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".gif", ".bmp", ".tif", ".tiff", ".webp")


def _image_kind(path: str) -> str | None:
    """The image format of the file ``path`` by its first bytes (``"JPEG"``), or None."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(16)
    except (OSError, ValueError):
        return None
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "WebP"
    return next((kind for magic, kind in IMAGE_SIGNATURES if head.startswith(magic)), None)


def _image_map_hint(name: str) -> str | None:
    """The message for an image map in a file not named ``.png`` (read as a text map, it
    was 'not a UTF-8 text map'), or None when ``name`` is no such file."""
    suffix = Path(name).suffix
    if suffix.lower() == ".png" or not _is_file(name):
        return None
    kind = _image_kind(name)
    if kind is None and suffix.lower() not in OTHER_IMAGE_SUFFIXES:
        return None
    png = str(Path(name).with_suffix(".png"))
    if kind == "PNG":
        return (
            f"map {name!r} is a PNG image named {suffix!r}: image maps are read only from "
            f"files ending in .png, so rename it to {png!r}"
        )
    what = f"a {kind} image" if kind else f"an image ({suffix})"
    return (
        f"map {name!r} is {what}, but only .png files are read as image maps (any other "
        f"file is read as a text map); convert it to PNG (e.g. save it as {png!r} in an "
        "image editor) and give that file"
    )


def _load_grid(spec: str | None, connectivity: int, slip: float) -> Any:
    import maxent_grid as mg

    name = mg.DEFAULT_MAP if spec is None else spec
    try:
        return mg.load_map(name, connectivity=connectivity, slip=slip)
    except (ValueError, TypeError, OSError) as error:
        message = _one_line(str(error))
        hint = _image_map_hint(name) if "not a UTF-8 text map" in message else None
        if hint is not None:
            message = hint
        elif _is_file(name) and name not in message:
            message = f"map {name!r}: {message}"
        raise CLIError(message) from None


def _state_of(grid: Any, cell: tuple[int, int], option: str) -> int:
    try:
        return int(grid.state_of(*cell))
    except ValueError as error:
        raise CLIError(f"{option}: {_one_line(str(error))}") from None


@dataclass(frozen=True)
class Endpoints:
    """The map after ``--start``/``--goal`` and what to mark on it."""

    grid: Any
    initial: np.ndarray | None  # None: the map's own initial distribution
    starts: np.ndarray | None  # None: the map's S cells


def place_endpoints(
    grid: Any, start: tuple[int, int] | None, goal: tuple[int, int] | None
) -> Endpoints:
    """Apply ``--start R,C`` and ``--goal R,C``.

    ``--goal`` makes that cell the only goal (the map is rebuilt from ``grid.cells`` with the
    ``G`` moved; a goal is terminal, so the terrain under it no longer matters).  ``--start``
    makes the initial distribution a point mass on that cell; the old ``S`` marks become free
    floor and the cell keeps its terrain (so a start in water still pays for water).
    """
    from maxent_grid import GridWorld

    if start is None and goal is None:
        return Endpoints(grid, None, None)
    start_state = _state_of(grid, start, "--start") if start is not None else None
    if goal is not None:
        _state_of(grid, goal, "--goal")  # off the map or a wall: a one-line error
    cells = np.array(grid.cells)
    if goal is not None:
        if start_state is None and cells[goal] == "S":
            raise CLIError(f"--goal: cell {goal[0]},{goal[1]} is the map's start cell")
        if start_state is not None and start == goal:
            raise CLIError(f"--start and --goal are the same cell {goal[0]},{goal[1]}")
        cells[cells == "G"] = "."
        cells[goal] = "G"
    if start is not None:
        if goal is None and grid.mdp.terminal[start_state]:
            raise CLIError(f"--start: cell {start[0]},{start[1]} is a goal")
        cells[cells == "S"] = "."
    rebuilt = GridWorld.from_cells(
        cells,
        connectivity=grid.connectivity,
        slip=grid.slip,
        cut_corners=grid.cut_corners,
        terrain_names=dict(zip(grid.terrain_chars, grid.terrain_names, strict=True)),
        name=grid.name,
    )
    if start is None:
        return Endpoints(rebuilt, None, None)
    state = int(rebuilt.state_of(*start))
    initial = np.zeros(rebuilt.n_states)
    initial[state] = 1.0
    return Endpoints(rebuilt, initial, np.array([state]))


def goal_distance(grid: Any, initial: np.ndarray | None) -> float:
    """Moves the farthest start state needs to reach a goal with certainty (``inf`` if none).

    Finite only for deterministic dynamics (with slip no path is certain) and a map with a
    goal; then it is a breadth-first search backwards from the goals.
    """
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import dijkstra

    mdp = grid.mdp
    if not mdp.terminal.any() or not mdp.is_deterministic:
        return math.inf
    live = np.flatnonzero(~mdp.terminal)
    sources = np.repeat(live, mdp.n_actions)
    targets = mdp.successors[live, :, 0].ravel()
    reverse = csr_array(
        (np.ones(sources.size), (targets, sources)), shape=(mdp.n_states, mdp.n_states)
    )
    distance = dijkstra(
        reverse,
        directed=True,
        indices=np.flatnonzero(mdp.terminal),
        unweighted=True,
        min_only=True,
    )
    start_mass = mdp.initial if initial is None else initial
    return float(np.max(distance[start_mass > 0]))


def goal_reachable(grid: Any, initial: np.ndarray | None, horizon: int) -> bool:
    """Whether every start state reaches a goal within ``horizon`` moves with certainty."""
    return goal_distance(grid, initial) <= horizon


def default_horizon(grid: Any, initial: np.ndarray | None) -> int:
    """The ``render`` / ``sample`` default horizon: twice the moves the farthest start needs
    to reach a goal with certainty (room for detours as long as the shortest path), or
    ``2 * (n_rows + n_cols)`` when no goal can be reached with certainty (slip, no goal)."""
    return _horizon_for(grid, goal_distance(grid, initial))


def _horizon_for(grid: Any, distance: float) -> int:
    if math.isfinite(distance):
        return max(1, 2 * int(distance))
    return 2 * (grid.shape[0] + grid.shape[1])


def initial_policy(
    grid: Any, cost: np.ndarray, horizon: int, temperature: float, terminal_cost: np.ndarray
) -> np.ndarray:
    """``pi_0(a | s)`` of the horizon-``H`` problem, in ``O(S A)`` memory.

    ``V_1`` of the ``H``-step problem is ``V_0`` of the ``(H-1)``-step problem (the cost is
    time-invariant), which :func:`~maxent_grid.expected_visitation` computes with
    checkpointing; then ``Q_0 = c + P V_1`` and ``pi_0 = exp((V_0 - Q_0)/tau)``.  This avoids
    the ``(H, S, A)`` arrays of :func:`~maxent_grid.soft_value_iteration`, which do not fit
    in memory on a 512x512 map.
    """
    import maxent_grid as mg

    mdp = grid.mdp
    if horizon == 1:
        next_values = terminal_cost
    else:
        # Any start works for V_0; a goal (terminal) start keeps the forward pass trivial
        # and feasible when the goal is enforced.
        probe = None
        if mdp.terminal.any():
            probe = np.zeros(mdp.n_states)
            probe[np.flatnonzero(mdp.terminal)[0]] = 1.0
        next_values = mg.expected_visitation(
            mdp,
            cost,
            horizon=horizon - 1,
            temperature=temperature,
            terminal_cost=terminal_cost,
            initial=probe,
        ).values
    q_values = cost + (mdp.transition_matrix() @ next_values).reshape(cost.shape)
    _, policy = mg.softmin_policy(q_values, temperature)
    policy[mdp.terminal] = 0.0
    return policy


# ------------------------------------------------------------------------ render
RENDER_EPILOG = """\
Examples:
  maxent-grid render -o campus.png
  maxent-grid render classroom --cost water=5,step_length=1 --policy -o classroom.svg
  maxent-grid render four-rooms --start 1,1 --goal 11,11 --temperature 0.5 --log -o rooms.pdf
  maxent-grid render classroom --demos demos.json -o demos.png   (paths over the visits)
  maxent-grid render terrain-64 --connectivity 8 --slip 0.1 --temperature 0.3 \\
      --dpi 300 --figsize 12.8,7.2 -o terrain-4k.png      (a 3840x2160 PNG)

Defaults: cost step_length=1 plus 0.5 per non-free terrain class; horizon twice the
shortest path from the start to the goal (2*(rows+cols) with slip or without a goal);
temperature 1.  The goal is enforced (terminal cost +inf off the goal) when the dynamics are
deterministic and every start reaches a goal within the horizon; otherwise the plain horizon
is used.  With a step cost of 1 at temperature 1, long wandering paths keep much of the
mass (n_actions * exp(-1) > 1); a lower --temperature or a higher step cost concentrates it
on short paths.  Cells are R,C with row 0 at the top (see 'maxent-grid maps').
Cells never visited (expected visits 0, e.g. off the paths at --temperature 0) are left
white: the dark colour at 0 on the colour bar marks cells visited very little, not never.
"""


def _add_dynamics_arguments(parser: argparse.ArgumentParser) -> None:
    """``--connectivity`` and ``--slip``: the map options every subcommand takes."""
    parser.add_argument(
        "--connectivity", type=int, choices=(4, 8), default=4, help="4 or 8 neighbours (default 4)"
    )
    parser.add_argument(
        "--slip",
        type=_real,
        default=0.0,
        metavar="P",
        help="slip probability in [0, 1) (default 0); use the options the demonstrations "
        "were recorded with",
    )


def _add_render_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "map",
        nargs="?",
        default=None,
        metavar="MAP",
        help="built-in map name, text map file or PNG map file (default: the built-in "
        "default map, campus)",
    )
    cost = parser.add_mutually_exclusive_group()
    cost.add_argument(
        "--cost",
        metavar="SPEC",
        help="linear cost weights as NAME=VALUE,... with terrain or feature names, e.g. "
        "water=5,grass=2,step_length=1 (unnamed features get 0)",
    )
    cost.add_argument(
        "--weights",
        metavar="FILE",
        help='JSON file {"weights": {"name": value}} or {"weights": [v0, v1, ...]} (one per '
        "feature, in the map's feature order)",
    )
    parser.add_argument(
        "--horizon",
        type=_bounded_int(MAX_HORIZON),
        metavar="H",
        help=f"number of actions, 1 to {MAX_HORIZON} (default: twice the shortest start-goal "
        "path, or 2*(rows+cols) with slip or without a goal)",
    )
    parser.add_argument(
        "--temperature",
        type=_real,
        default=1.0,
        metavar="T",
        help="tau >= 0 (default 1; 0 is the hard-min planner: render draws it, while "
        "sample, fit and score need tau > 0)",
    )
    parser.add_argument("--start", type=_cell, metavar="R,C", help="start cell (row,col)")
    parser.add_argument("--goal", type=_cell, metavar="R,C", help="the single goal cell (row,col)")
    parser.add_argument("--log", action="store_true", help="logarithmic colour scale")
    parser.add_argument(
        "--policy", action="store_true", help="overlay arrows of the most probable first action"
    )
    parser.add_argument(
        "--demos",
        metavar="FILE",
        help="demonstration set (.json or .csv) to draw as paths over the visitation map",
    )
    _add_dynamics_arguments(parser)
    parser.add_argument(
        "--dpi",
        type=_dpi,
        default=DEFAULT_DPI,
        metavar="D",
        help=f"resolution, {DPI_RANGE[0]:g} to {DPI_RANGE[1]:g} (default 150)",
    )
    parser.add_argument(
        "--figsize",
        type=_figsize,
        metavar="W,H",
        help="figure size in inches (default: fitted to the map); 12.8,7.2 at --dpi 300 is 4K",
    )
    parser.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="output file: .png, .svg or .pdf"
    )


def run_render(args: argparse.Namespace) -> int:
    """``maxent-grid render``: see :data:`RENDER_EPILOG`."""
    from ._io import FIGURE_FORMATS

    output = _output_path(args.output, FIGURE_FORMATS)
    _distinct_output(output, args.map, args.weights, args.demos)
    # Validate the cheap inputs before loading anything heavy.
    if args.cost is not None:
        user_weights: Any = parse_cost_spec(args.cost)
        option = "--cost"
    elif args.weights is not None:
        user_weights = read_weights_file(args.weights)
        option = "--weights"
    else:
        user_weights, option = None, ""
    if args.temperature < 0:
        raise CLIError(f"argument --temperature: {args.temperature:g} must be >= 0")
    if not 0.0 <= args.slip < 1.0:
        raise CLIError(f"argument --slip: {args.slip:g} must be in [0, 1)")
    if args.figsize is not None:  # known now: refuse a huge image before any work
        _check_image_size(args.figsize, args.dpi)

    import maxent_grid as mg

    grid = _load_grid(args.map, args.connectivity, args.slip)
    table = isinstance(user_weights, np.ndarray)
    if table and (args.start is not None or args.goal is not None):
        raise CLIError("--start/--goal cannot be combined with a cost table from --weights")
    weights = (
        default_weights(grid)
        if user_weights is None
        else user_weights
        if table
        else resolve_weights(grid, user_weights, option)
    )
    placed = place_endpoints(grid, args.start, args.goal)
    grid = placed.grid
    # A terrain class can vanish under a moved goal; its weight then has no cell to act on.
    cost = cost_from_weights(grid, weights, option)
    demos = None if args.demos is None else _load_demos(args.demos, grid, "--demos", args)
    n_rows, n_cols = grid.shape
    distance = goal_distance(grid, placed.initial)
    horizon = args.horizon if args.horizon is not None else _horizon_for(grid, distance)

    if distance <= horizon:
        terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
        goal_note = "goal enforced"
    else:
        terminal_cost = np.zeros(grid.n_states)
        if not grid.mdp.terminal.any():
            goal_note = "no goal"
        elif not grid.mdp.is_deterministic:
            goal_note = "goal not enforced (slip)"
        elif np.isinf(distance):
            goal_note = "goal not enforced (not reachable from the start)"
        else:
            goal_note = "goal not enforced (not reachable within the horizon)"
    # The figure (its default size follows the map's shape) before the expensive solve,
    # so that an image too large is refused at once.
    ax = _render_axes(grid, args.figsize, args.dpi)
    note_long_solve("render", grid.mdp, horizon)
    try:
        visitation = mg.expected_visitation(
            grid.mdp,
            cost,
            horizon=horizon,
            temperature=args.temperature,
            terminal_cost=terminal_cost,
            initial=placed.initial,
        )
        policy = (
            initial_policy(grid, cost, horizon, args.temperature, terminal_cost)
            if args.policy
            else None
        )
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None

    from . import plot

    plot.plot_visitation(grid, visitation.states, ax=ax, log=args.log, starts=placed.starts)
    if policy is not None:
        stride = max(1, math.ceil(max(grid.shape) / MAX_ARROWS_PER_SIDE))
        plot.plot_policy(grid, policy, ax=ax, stride=stride, color="white", edgecolor="black")
    if demos is not None:
        plot.plot_trajectories(grid, demos, ax=ax, color=DEMO_COLOR)
        goal_note += f", {_plural(len(demos), 'demonstration')} drawn"
    name = grid.name or "map"
    ax.set_title(
        f"{name}: expected visits, horizon {horizon}, temperature {args.temperature:g}",
        fontsize="medium",
    )
    try:
        plot.save_figure(ax.figure, output)
    except OSError as error:
        raise _cannot_write(output, error) from None
    except ValueError as error:
        raise CLIError(f"cannot write {str(output)!r}: {_one_line(str(error))}") from None
    _say(
        f"rendered {name} ({n_rows}x{n_cols}, {_plural(grid.n_states, 'state')}), horizon "
        f"{horizon}, temperature {args.temperature:g}, {goal_note} -> {output}"
    )
    return 0


# -------------------------------------------------------------------------- maps
MAPS_EPILOG = """\
Example:
  maxent-grid maps
  maxent-grid render four-rooms -o four-rooms.png
"""


def _add_maps_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options yet


def run_maps(args: argparse.Namespace) -> int:
    """``maxent-grid maps``: one line per built-in map."""
    del args
    import maxent_grid as mg

    rows = []
    for info in mg.list_maps():
        grid = mg.load_map(info.name)
        size = f"{grid.shape[0]}x{grid.shape[1]}"
        default = " (default)" if info.name == mg.DEFAULT_MAP else ""
        rows.append((info.name, size, str(grid.n_states), info.description + default))
    header = ("name", "size", "states", "description")
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(3)]
    for name, size, states, description in [header, *rows]:
        _say(f"{name:<{widths[0]}}  {size:>{widths[1]}}  {states:>{widths[2]}}  {description}")
    return 0


# --------------------------------------------------------------------- progress
def note_long_solve(command: str, mdp: Any, horizon: int, stream: Any = None) -> bool:
    """Say on a terminal's stderr that ``command``'s solve of ``horizon`` steps on ``mdp``
    will take a while, when its work reaches :data:`LONG_SOLVE_WORK`; return whether it did.

    Silent when the stream is not a terminal (piped or redirected), as :class:`Progress` is,
    so that scripts see only errors on stderr, and beyond the work limit
    (:data:`~maxent_grid._validation.MAX_BACKUP_ENTRIES`), which the solve refuses at once.
    """
    from ._validation import MAX_BACKUP_ENTRIES

    stream = sys.stderr if stream is None else stream
    work = mdp.n_states * mdp.n_actions * horizon
    if work < LONG_SOLVE_WORK or not getattr(stream, "isatty", lambda: False)():
        return False
    if work > MAX_BACKUP_ENTRIES:  # the solve refuses it at once, with its own message
        return False
    stream.write(
        f"{PROG} {command}: solving {mdp.n_states:,} states x {mdp.n_actions} actions x "
        f"{horizon:,} steps ({float(work):.2g} state-action-steps), which takes a while; "
        "Ctrl-C stops it\n"
    )
    stream.flush()
    return True


class Progress:
    """A one-line progress bar on a terminal's stderr; silent when stderr is piped."""

    def __init__(self, total: int, label: str, stream: Any = None) -> None:
        self.total, self.label = max(1, int(total)), label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.count = 0

    def __call__(self, step: int, loss: float) -> None:
        if not self.enabled:
            return
        self.count = min(int(step), self.total)
        filled = int(30 * self.count / self.total)
        bar = "#" * filled + "." * (30 - filled)
        self.stream.write(f"\r{self.label} [{bar}] {self.count}/{self.total}  loss {loss:.5g}")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _json_bytes(document: Mapping[str, Any]) -> bytes:
    return (json.dumps(document, indent=1, allow_nan=False) + "\n").encode("utf-8")


def _recorded_map_options(path: str) -> dict[str, Any] | None:
    """The ``metadata.map_options`` a JSON demonstration file records (``sample`` writes
    them), or None."""
    options = _stored(path, "metadata")
    options = options.get("map_options") if isinstance(options, dict) else None
    return options if isinstance(options, dict) else None


def _options_hint(path: str, args: argparse.Namespace | None) -> str:
    """A hint naming the map options the file was recorded with, where this command's
    differ (a 4-connected demonstration read with ``--connectivity 8`` takes impossible
    steps: the action numbers mean other moves)."""
    recorded = _recorded_map_options(path)
    if args is None or recorded is None:
        return ""
    defaults = {"connectivity": 4, "slip": 0.0}
    differ = []
    for key, default in defaults.items():
        value = recorded.get(key, default)
        if isinstance(value, int | float) and not isinstance(value, bool):
            if value != getattr(args, key, default):
                differ.append(f"--{key} {value:g}")
    if not differ:
        return ""
    mine = ", ".join(f"--{key} {getattr(args, key):g}" for key in defaults)
    return (
        f"; the file records {', '.join(differ)} in its map_options and this command uses "
        f"{mine}: run it with the file's options"
    )


def _load_demos(path: str, grid: Any, option: str, args: argparse.Namespace | None = None):
    """``load_demonstrations(path, grid)``, any problem with the file a :class:`CLIError`
    that starts with ``option`` (and names the file once)."""
    import maxent_grid as mg

    try:
        return mg.load_demonstrations(path, grid)
    except (ValueError, TypeError, OSError) as error:  # all the loaders raise for a bad file
        message = _one_line(str(error))
        if repr(str(path)) not in message and str(path) not in message:
            message = f"{str(path)!r}: {message}"
        hint = _options_hint(path, args)
        if hint:
            message = message.rstrip(".") + hint
        raise CLIError(f"{option}: {message}") from None


def _demo_horizon(
    demos: Any, grid: Any, horizon: int | None, source: str | None = None
) -> tuple[int, np.ndarray]:
    """Horizon (default: the longest demonstration) and the terminal cost to use.

    When every demonstration ends at a goal and the dynamics are deterministic, the goal
    is enforced (``+inf`` terminal cost elsewhere), as in ``render``.

    Parameters
    ----------
    demos : sequence of Trajectory
    grid : GridWorld
    horizon : int or None
        The horizon to use; None for the longest demonstration.
    source : str, optional
        Where ``horizon`` comes from when the user did not give ``--horizon``, e.g.
        ``"stored in the weights file 'w.json'"``; the messages then name it instead of
        an option the user never gave.

    Returns
    -------
    (int, ndarray)
        The horizon and the terminal cost.
    """
    given = horizon is not None and source is None  # from --horizon
    longest = max(len(xi) for xi in demos)
    if horizon is None and longest == 0:
        raise CLIError(
            "every demonstration is a single cell (no moves), so the horizon cannot be "
            "taken from them; give --horizon"
        )
    horizon = longest if horizon is None else horizon
    if horizon < longest:
        where = f"--horizon {horizon}" if source is None else f"the horizon {horizon} {source}"
        raise CLIError(
            f"{where} is shorter than the longest demonstration "
            f"({_plural(longest, 'step')}); give --horizon {longest} or more"
        )
    ends = np.array([xi.states[-1] for xi in demos])
    if grid.mdp.terminal[ends].all() and grid.mdp.is_deterministic:
        # (with slip no policy reaches the goal for sure: +inf elsewhere would make every
        # path impossible, so, as in render, the goal is not enforced)
        return horizon, np.where(grid.mdp.terminal, 0.0, np.inf)
    for i, xi in enumerate(demos):
        if len(xi) < horizon and not grid.mdp.terminal[xi.states[-1]]:
            if given:
                where = f"--horizon {horizon}"
            elif source is not None:
                where = f"the horizon {horizon} {source}"
            else:
                where = f"the default horizon {horizon} (the longest demonstration)"
            raise CLIError(
                f"demonstration {i} has {_plural(len(xi), 'step')} and does not end at a "
                f"goal; with {where} every demonstration needs {_plural(horizon, 'step')} "
                f"or a goal{_horizon_suggestion(demos, grid, longest)}"
            )
    return horizon, np.zeros(grid.n_states)


def _horizon_suggestion(demos: Any, grid: Any, longest: int) -> str:
    """``"; give --horizon 5"`` when one horizon fits every demonstration (each one that
    does not end at a goal is exactly that long), else why none does."""
    short = sorted({len(xi) for xi in demos if not grid.mdp.terminal[xi.states[-1]]})
    if len(short) == 1 and short[0] >= max(longest, 1):
        return f"; give --horizon {short[0]}"
    return (
        "; no single --horizon fits them all: the demonstrations that do not end at a goal "
        f"are {', '.join(map(str, short[:5]))}{', ...' if len(short) > 5 else ''} steps long, "
        f"and the horizon must equal each of them and be at least {max(longest, 1)}"
    )


FIT_EPILOG = """\
Examples:
  maxent-grid sample --map classroom --cost water=5,step_length=1 -n 50 -o demos.json
  maxent-grid fit demos.json --map classroom -o weights.json
  maxent-grid fit demos.json --map classroom --method learch -o cost.json
  maxent-grid render classroom --weights weights.json -o fitted.png

Writes the learned cost (linear methods: {"weights": {feature: value}}; learch: a per
state-action "cost" table) with the fit's history, and the learning curve as an image beside
it: OUT with the suffix .curve.png (weights.json -> weights.curve.png, a name no render
output of yours is likely to have), or --curve PATH.  Both paths are printed.  The horizon
defaults to the longest demonstration; when every demonstration ends at a goal the goal is
enforced.
"""


def curve_path(output: str | os.PathLike[str]) -> Path:
    """Default learning-curve path of ``fit -o OUT``: ``OUT`` with the suffix ``.curve.png``.

    ``weights.json`` gives ``weights.curve.png``: not ``weights.png``, which a user's own
    ``render ... -o weights.png`` may already have written (and ``fit`` replaced).

    Parameters
    ----------
    output : str or path-like
        The ``-o`` path of ``fit`` (a ``.json`` file).

    Returns
    -------
    Path
    """
    return Path(output).with_suffix(".curve.png")


def _add_fit_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("demos", metavar="DEMOS", help="demonstration set (.json or .csv)")
    parser.add_argument("--map", required=True, metavar="MAP", help="map name or file")
    parser.add_argument(
        "--method",
        choices=("maxent", "learch", "max-margin"),
        default="maxent",
        help="linear MaxEnt (L-BFGS), MaxEnt-LEARCH with regression trees, or max-margin "
        "planning (default maxent)",
    )
    parser.add_argument(
        "--horizon",
        type=_bounded_int(MAX_HORIZON),
        metavar="H",
        help=f"number of actions, 1 to {MAX_HORIZON} (default: the longest demonstration)",
    )
    parser.add_argument(
        "--temperature",
        type=_positive_real,
        default=1.0,
        metavar="T",
        help="tau > 0 for maxent and learch (default 1)",
    )
    parser.add_argument(
        "--rounds",
        type=_positive_int,
        default=60,
        metavar="N",
        help="boosting rounds for learch and max-margin (default 60)",
    )
    _add_dynamics_arguments(parser)
    parser.add_argument(
        "--curve",
        metavar="PATH",
        help="learning-curve image, .png, .svg or .pdf (default: OUT with the suffix "
        ".curve.png, e.g. weights.json -> weights.curve.png)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="output .json")


def run_fit(args: argparse.Namespace) -> int:
    """``maxent-grid fit``: learn a cost from demonstrations."""
    from ._io import FIGURE_FORMATS

    output = _output_path(args.output, ("json",))
    curve = _output_path(
        args.curve or str(curve_path(output)),
        FIGURE_FORMATS,
        "--curve" if args.curve else "the default --curve (OUT with the suffix .curve.png)",
    )
    _distinct_output(output, args.demos, args.map)
    _distinct_output(curve, args.demos, args.map)
    import maxent_grid as mg

    grid = _load_grid(args.map, args.connectivity, args.slip)
    demos = list(_load_demos(args.demos, grid, "DEMOS", args))
    horizon, terminal_cost = _demo_horizon(demos, grid, args.horizon)
    common = dict(horizon=horizon, terminal_cost=terminal_cost)
    total = 500 if args.method == "maxent" else args.rounds
    progress = Progress(total, f"fit {args.method}")
    try:
        if args.method == "maxent":
            fit = mg.fit_maxent_linear(
                grid.mdp,
                grid.features,
                demos,
                temperature=args.temperature,
                callback=progress,
                **common,
            )
        elif args.method == "learch":
            fit = mg.fit_maxent_learch(
                grid.mdp,
                grid.features,
                demos,
                temperature=args.temperature,
                n_rounds=args.rounds,
                callback=progress,
                **common,
            )
        else:
            fit = mg.fit_max_margin(
                grid.mdp, grid.features, demos, n_rounds=args.rounds, callback=progress, **common
            )
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None
    finally:
        progress.close()
    document: dict[str, Any] = {
        "format": "maxent_grid.weights",
        "method": args.method,
        "map": grid.name,
        "horizon": horizon,
        "temperature": 0.0 if args.method == "max-margin" else args.temperature,
        "converged": bool(fit.converged),
    }
    weights = getattr(fit, "weights", None)
    if weights is not None:
        document["weights"] = dict(zip(grid.feature_names, map(float, weights), strict=True))
    else:
        document["cost"] = np.asarray(fit.cost).round(12).tolist()
    document["history"] = {
        "loss": [float(v) for v in fit.history.loss],
        "gap_max": [float(v) for v in fit.history.gap_max],
    }
    from . import plot

    ax = plot.plot_learning_curve({"objective": fit.history.loss}, xlabel="evaluation")
    ax.set_title(
        f"{args.method} on {grid.name}: {_plural(len(demos), 'demonstration')}", fontsize="medium"
    )
    from ._io import write_files_atomic

    try:  # both files or neither
        write_files_atomic(
            [(output, _json_bytes(document)), (curve, plot.figure_bytes(ax, curve.suffix))]
        )
    except OSError as error:
        raise _cannot_write(output, error) from None
    except ValueError as error:
        raise CLIError(f"cannot write {str(curve)!r}: {_one_line(str(error))}") from None
    status = "converged" if fit.converged else "not converged"
    _say(
        f"fit {args.method} on {grid.name} ({_plural(len(demos), 'demonstration')}, horizon "
        f"{horizon}, {status}) -> {output}; learning curve -> {curve}"
    )
    return 0


SCORE_EPILOG = """\
Examples:
  maxent-grid fit demos.json --map classroom -o weights.json
  maxent-grid score demos.json --map classroom --weights weights.json -o scores.csv

Writes one CSV row per demonstration, most anomalous first: the exact log-likelihood
log p(xi | s0) (higher = more normal), the chapter's min-cost approximation
-(cost - min cost)/tau, both per step, and the number of steps.  The horizon defaults to
the longest demonstration (or the fit's horizon stored in the weights file); the goal is
enforced when every demonstration ends at a goal, as in fit.
"""


def _add_score_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("demos", metavar="DEMOS", help="demonstration set (.json or .csv)")
    parser.add_argument("--map", required=True, metavar="MAP", help="map name or file")
    parser.add_argument(
        "--weights", required=True, metavar="FILE", help="weights or cost JSON (from fit)"
    )
    parser.add_argument(
        "--horizon",
        type=_bounded_int(MAX_HORIZON),
        metavar="H",
        help=f"number of actions, 1 to {MAX_HORIZON} (default: the longest demonstration, "
        "or the fit's horizon stored in the weights file)",
    )
    parser.add_argument(
        "--temperature",
        type=_positive_real,
        metavar="T",
        help="tau > 0 (default: the weights file's, else 1)",
    )
    _add_dynamics_arguments(parser)
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="output .csv")


def _stored(path: str, key: str) -> Any:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # (RecursionError: deep nesting)
        return None
    return data.get(key) if isinstance(data, dict) else None


def run_score(args: argparse.Namespace) -> int:
    """``maxent-grid score``: anomaly scores of demonstrations, most anomalous first."""
    import csv
    import io

    from ._io import write_bytes_atomic

    output = _output_path(args.output, ("csv",))
    _distinct_output(output, args.demos, args.weights, args.map)
    user = read_weights_file(args.weights)
    import maxent_grid as mg

    grid = _load_grid(args.map, args.connectivity, args.slip)
    cost = cost_from_weights(grid, user, "--weights")
    demos = list(_load_demos(args.demos, grid, "DEMOS", args))
    stored_horizon = _stored(args.weights, "horizon")
    requested, source = args.horizon, None
    if (
        requested is None
        and isinstance(stored_horizon, int)
        and not isinstance(stored_horizon, bool)
        and stored_horizon >= 1
    ):
        # the fit's horizon when every demonstration fits in it, else (requested None)
        # the default: the longest demonstration
        if stored_horizon >= max(len(xi) for xi in demos):
            requested = stored_horizon
            source = f"stored in the weights file {args.weights!r} (the fit's horizon)"
    horizon, terminal_cost = _demo_horizon(demos, grid, requested, source)
    stored_tau = _stored(args.weights, "temperature")
    tau = args.temperature
    if tau is None:
        tau = float(stored_tau) if isinstance(stored_tau, int | float) and stored_tau > 0 else 1.0
    note_long_solve("score", grid.mdp, horizon)
    try:
        scores = mg.score_demonstrations(
            grid.mdp, cost, demos, horizon=horizon, temperature=tau, terminal_cost=terminal_cost
        )
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None
    order = np.argsort(scores.log_likelihood, kind="stable")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        [
            "rank",
            "demo",
            "log_likelihood",
            "log_likelihood_per_step",
            "min_cost_score",
            "min_cost_score_per_step",
            "steps",
        ]
    )
    per_step = scores.log_likelihood_per_step
    approx_per_step = scores.min_cost_score_per_step
    for rank, i in enumerate(order, start=1):
        writer.writerow(
            [
                rank,
                int(i),
                f"{scores.log_likelihood[i]:.10g}",
                f"{per_step[i]:.10g}",
                f"{scores.min_cost_score[i]:.10g}",
                f"{approx_per_step[i]:.10g}",
                int(scores.lengths[i]),
            ]
        )
    try:
        write_bytes_atomic(output, buffer.getvalue().encode("utf-8"))
    except OSError as error:
        raise _cannot_write(output, error) from None
    worst = int(order[0])
    _say(
        f"scored {_plural(len(demos), 'demonstration')} on {grid.name} (horizon {horizon}, "
        f"temperature {tau:g}); most anomalous: demo {worst} "
        f"(log p = {scores.log_likelihood[worst]:.4g}) -> {output}"
    )
    return 0


SAMPLE_EPILOG = """\
Examples:
  maxent-grid sample --map classroom --cost water=5,step_length=1 -n 100 -o demos.json
  maxent-grid sample --map campus --weights weights.json -n 20 --seed 3 -o demos.csv

Draws N trajectories from the MaxEnt model of the cost (default: the render default cost),
from the map's start distribution, at --temperature (default 1), with the same goal rule and
default horizon as render.  The same --seed gives the same file.
"""


def _add_sample_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", required=True, metavar="MAP", help="map name or file")
    cost = parser.add_mutually_exclusive_group()
    cost.add_argument("--cost", metavar="SPEC", help="NAME=VALUE,... as in render")
    cost.add_argument("--weights", metavar="FILE", help="weights or cost JSON (from fit)")
    parser.add_argument(
        "-n",
        type=_bounded_int(MAX_TRAJECTORIES),
        default=10,
        metavar="N",
        help="number of trajectories (default 10)",
    )
    parser.add_argument(
        "--horizon",
        type=_bounded_int(MAX_HORIZON),
        metavar="H",
        help=f"number of actions, 1 to {MAX_HORIZON} (default: as in render)",
    )
    parser.add_argument(
        "--temperature",
        type=_positive_real,
        default=1.0,
        metavar="T",
        help="tau > 0 (default 1; sampling needs tau > 0, render takes 0 as hard-min)",
    )
    parser.add_argument(
        "--seed", type=_seed, default=0, metavar="S", help="random seed >= 0 (default 0)"
    )
    _add_dynamics_arguments(parser)
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help=".json or .csv")


def run_sample(args: argparse.Namespace) -> int:
    """``maxent-grid sample``: draw trajectories from the MaxEnt model of a cost."""
    output = _output_path(args.output, ("json", "csv"))
    _distinct_output(output, args.weights, args.map)
    if args.cost is not None:
        user, option = parse_cost_spec(args.cost), "--cost"
    elif args.weights is not None:
        user, option = read_weights_file(args.weights), "--weights"
    else:
        user, option = None, ""
    import maxent_grid as mg

    grid = _load_grid(args.map, args.connectivity, args.slip)
    cost = cost_from_weights(grid, default_weights(grid) if user is None else user, option)
    distance = goal_distance(grid, None)
    horizon = args.horizon if args.horizon is not None else _horizon_for(grid, distance)
    enforce = distance <= horizon
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf) if enforce else None
    note_long_solve("sample", grid.mdp, horizon)
    try:
        # (values at checkpoints, policies recomputed per stretch: no (H, S, A) arrays,
        # which on terrain-512 would take 20 GB)
        demos = mg.sample_from_cost(
            grid.mdp,
            cost,
            args.n,
            args.seed,
            horizon=horizon,
            temperature=args.temperature,
            terminal_cost=terminal_cost,
        )
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None
    try:
        mg.save_demonstrations(
            output,
            demos,
            grid=grid,
            metadata=None
            if output.suffix.lower() == ".csv"
            else {
                # (the map options the demonstrations are only valid with: a fit or a
                # render with other ones names them when a step turns out impossible)
                "map_options": {"connectivity": args.connectivity, "slip": args.slip},
                "sampled_from": {
                    "horizon": horizon,
                    "temperature": args.temperature,
                    "seed": args.seed,
                    "goal_enforced": bool(enforce),
                },
            },
        )
    except OSError as error:
        raise _cannot_write(output, error) from None
    except ValueError as error:
        raise CLIError(_one_line(str(error))) from None
    _say(
        f"sampled {_plural(args.n, 'trajectory', 'trajectories')} on {grid.name} (horizon "
        f"{horizon}, temperature {args.temperature:g}, seed {args.seed}) -> {output}"
    )
    return 0


# -------------------------------------------------------------------- dispatcher
@dataclass(frozen=True)
class Subcommand:
    """One ``maxent-grid`` subcommand: its parser setup and the function that runs it."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    epilog: str


#: The subcommands, in ``--help`` order.
SUBCOMMANDS: tuple[Subcommand, ...] = (
    Subcommand(
        "render",
        "draw the expected visitation of a map to a PNG, SVG or PDF",
        _add_render_arguments,
        run_render,
        RENDER_EPILOG,
    ),
    Subcommand(
        "maps",
        "list the built-in maps with their sizes and descriptions",
        _add_maps_arguments,
        run_maps,
        MAPS_EPILOG,
    ),
    Subcommand(
        "fit",
        "learn a cost from demonstrations (maxent, learch or max-margin)",
        _add_fit_arguments,
        run_fit,
        FIT_EPILOG,
    ),
    Subcommand(
        "score",
        "anomaly scores of demonstrations under a cost, most anomalous first",
        _add_score_arguments,
        run_score,
        SCORE_EPILOG,
    ),
    Subcommand(
        "sample",
        "draw trajectories from the MaxEnt model of a cost",
        _add_sample_arguments,
        run_sample,
        SAMPLE_EPILOG,
    ),
)

MAIN_EPILOG = """\
Examples:
  maxent-grid maps
  maxent-grid render -o campus.png
  maxent-grid render classroom --cost water=5,step_length=1 --policy -o classroom.png

Run 'maxent-grid COMMAND --help' for the options of a command.
"""


def build_parser() -> argparse.ArgumentParser:
    """The ``maxent-grid`` argument parser with one subparser per :data:`SUBCOMMANDS` entry."""
    from . import __version__

    parser = _Parser(
        prog=PROG,
        description="Maximum-entropy inverse optimal control on grid worlds.",
        epilog=MAIN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in SUBCOMMANDS:
        sub = subparsers.add_parser(
            command.name,
            help=command.help,
            description=command.help[0].upper() + command.help[1:] + ".",
            epilog=command.epilog,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        command.add_arguments(sub)
        sub.set_defaults(run=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``maxent-grid`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as done:  # --help / --version
            _flush_stdout()  # (help on a full stdout is an error, not status 0)
            return int(done.code or 0) if not isinstance(done.code, str) else EXIT_USAGE
        if args.command is None:
            names = ", ".join(c.name for c in SUBCOMMANDS)
            raise CLIError(f"a command is required ({names}); see 'maxent-grid --help'")
        status = int(args.run(args))
        _flush_stdout()  # a closed, full or broken stdout shows here, not at interpreter exit
        return status
    except _StdoutError as error:
        # stdout is closed (``>&-``) or full (``>/dev/full``): say so on stderr, and point
        # stdout at /dev/null so that the interpreter's final flush does not fail again.
        # Output files are complete: they were written (atomically) before the summary.
        _silence_stdout()
        print(f"{PROG}: error: {_one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    except CLIError as error:
        print(f"{PROG}: error: {_one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        # Ctrl-C: one line, no traceback from wherever the solve was.  Output files are
        # written atomically, so none is left half-written.
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of a pipe (``maxent-grid maps | head -1``) stopped reading: stop
        # quietly, as command-line tools do, with stdout pointed at /dev/null so that the
        # interpreter's final flush does not fail again.
        _silence_stdout()
        return EXIT_BROKEN_PIPE

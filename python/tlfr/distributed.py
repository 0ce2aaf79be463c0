"""Reconstruction on a Dask cluster: many frames at once, or one frame tile by tile.

:func:`reconstruct_frames` runs one task per frame (a sample buffer's path in, an image's
path out); :func:`reconstruct_tiled` cuts one ``.tlfr`` frame into tiles, one task each, every
task reading only its tile's samples through the file's spatial index, and assembles the
parts into the image the whole buffer gives in memory, bit for bit. Tasks are pure functions
of file paths: the workers share the files' paths (a shared file system) and need ``tlfr``
installed, nothing else. Both take the options of :func:`tlfr.reconstruct` and return one
timing record per task.

``client=None`` uses the current default client (:func:`distributed.get_client`) where there
is one, else starts a :class:`distributed.LocalCluster` of one single-threaded worker process
per core for the call and closes it after. Pass ``Client("tcp://scheduler:8786")`` to run on
an existing deployment. Needs ``dask[distributed]``: ``pip install tlfr[distributed]``.

>>> from tlfr import distributed
>>> records = distributed.reconstruct_frames(["f0.tlfr", "f1.tlfr"], ["f0.exr", "f1.exr"])
>>> records = distributed.reconstruct_tiled("big.tlfr", "big.exr", tile=256, rps=64)
"""

from __future__ import annotations

import contextlib
import inspect
import os
import time
import uuid
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

from . import _tlfr
from .denoise import reconstruct as _reconstruct

#: What ``pip`` installs to make Dask available.
INSTALL_HINT = "pip install tlfr[distributed]"

#: Image formats written, by extension (as ``tlfr reconstruct -o``).
IMAGE_EXTENSIONS = (".exr", ".pfm", ".png")

#: Times a task that raised runs again before its error is reported (``retries=``).
DEFAULT_RETRIES = 2

_Path = Union[str, "os.PathLike[str]"]
Record = Dict[str, Any]

#: The options of ``tlfr.reconstruct`` (its buffer aside), ``denoise`` included.
_OPTIONS = tuple(inspect.signature(_tlfr.reconstruct).parameters)[1:] + ("denoise",)


def _distributed():
    """The ``distributed`` module, or an ImportError that says how to install it."""
    try:
        import distributed
    except ImportError as error:
        raise ImportError(
            f"reconstruction on a Dask cluster needs dask[distributed]: {INSTALL_HINT}"
        ) from error
    return distributed


def _cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@contextlib.contextmanager
def _client_for(client) -> Iterator[Any]:
    """``client``; else the default client; else a local cluster's, closed on exit."""
    distributed = _distributed()
    if client is None:
        try:
            client = distributed.get_client()
        except ValueError:
            client = None
    if client is not None:
        yield client
        return
    with distributed.LocalCluster(n_workers=_cores(), threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        with distributed.Client(cluster) as local:
            yield local


def _checked_options(function: str, options: Dict[str, Any]) -> Tuple[Dict[str, Any], bool]:
    """The options of ``tlfr.reconstruct`` among ``options`` without ``stats``, and whether
    ``stats`` asks for each task's stats; a TypeError names an option it does not take.
    ``threads=None`` becomes 1: the cluster's workers are the parallelism."""
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise TypeError(f"{function}() got unexpected keyword arguments {unknown}: the options "
                        f"are those of tlfr.reconstruct ({', '.join(_OPTIONS)})")
    chosen = dict(options)
    stats = bool(chosen.pop("stats", False))
    if chosen.get("threads") is None:
        chosen["threads"] = 1
    return chosen, stats


def _check_output(output: str) -> None:
    """Refuses an output that is not an image's path (so never a sample buffer's)."""
    if os.path.splitext(output)[1].lower() not in IMAGE_EXTENSIONS:
        raise ValueError(f"{output}: unknown image extension (expected "
                         f"{', '.join(IMAGE_EXTENSIONS)})")


def _check_writable(output: str) -> None:
    """On a worker, before any work: refuses an output whose folder does not exist or cannot
    be written."""
    folder = os.path.dirname(os.path.abspath(output))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{output}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise PermissionError(f"{output}: the folder {folder} is not writable")


def _worker_address() -> str:
    """The address of the Dask worker running the current task ("local" outside one)."""
    try:
        return _distributed().get_worker().address
    except ValueError:
        return "local"


def _with_context(error: BaseException, label: str, path: str) -> BaseException:
    """``error`` with ``label`` (the frame or tile) and ``path`` (its file, where the message
    does not name it already) in front of its message; of the same type where that type takes
    a message alone."""
    message = str(error)
    where = label if path in message else f"{label} of {path}"
    message = f"{where}: {message}"
    try:
        return type(error)(message)
    except Exception:
        return RuntimeError(f"{message} ({type(error).__name__})")


def _results(futures: Sequence[Any], places: Sequence[Tuple[str, str]]) -> List[Any]:
    """The futures' results once all are done; else the first failure, raised with its place
    (a label and a file) and the count of the other failures."""
    errors = [future.exception() for future in futures]  # each once it is done
    failed = [(error, place) for error, place in zip(errors, places) if error is not None]
    if failed:
        error, (label, path) = failed[0]
        if len(failed) > 1:
            others = len(failed) - 1
            label += f" ({others} other task{'s' if others > 1 else ''} failed too)"
        raise _with_context(error, label, path) from error
    return [future.result() for future in futures]


def _pixels_read(plan: Any, window: Tuple[int, int, int, int]) -> int:
    """The pixels whose samples a tile reads: the tile and its guard band, within the image.
    As a task's priority it starts the costliest tiles first, so that the last to end are
    short and the workers end together."""
    _, _, columns, rows = plan.region(window)
    return columns * rows


def _key(kind: str, index: int, run: str) -> str:
    """A readable key of a task of one call, unique to the call."""
    return f"tlfr-{kind}-{index}-{run}"


# Tasks: module-level functions of paths and picklable values, so that a worker runs them
# from its own installed tlfr.


class _Clock:
    """The wall and CPU time of a task from its start."""

    def __init__(self):
        self.wall = time.perf_counter()
        self.cpu = time.process_time()

    def record(self) -> Record:
        """The worker, the seconds since the start and the worker process's CPU seconds."""
        return {"worker": _worker_address(), "seconds": time.perf_counter() - self.wall,
                "cpu_seconds": time.process_time() - self.cpu}


def _reconstruct_frame(input: str, output: str, options: Dict[str, Any],
                       exposure: float) -> Tuple[int, Dict[str, Any]]:
    """Reconstructs the buffer at ``input`` into the image at ``output``; the samples read and
    the stats."""
    _check_writable(output)
    buffer = _tlfr.load(input)
    image, stats = _reconstruct(buffer, stats=True, **options)
    _tlfr.write_image(output, image, exposure=exposure)
    return len(buffer), stats


def _frame_task(index: int, input: str, output: str, options: Dict[str, Any], exposure: float,
                stats: bool) -> Record:
    """One frame's task: the frame reconstructed and written, its record."""
    clock = _Clock()
    samples, run_stats = _reconstruct_frame(input, output, options, exposure)
    record = {"task": "frame", "frame": index, "input": input, "output": output,
              **clock.record(), "samples_read": samples}
    if stats:
        record["stats"] = run_stats
    return record


def _plan_task(input: str, tile: int, output: str) -> Tuple[Any, Record]:
    """The tile plan of ``input`` (one pass over its samples), and its record; first refuses
    an ``output`` that cannot be written."""
    clock = _Clock()
    _check_writable(output)
    plan = _tlfr.plan_tiles(input, tile)
    return plan, {"task": "plan", "input": input, **clock.record(),
                  "samples_read": plan.sample_count}


def _tile_part(input: str, plan: Any, index: int, options: Dict[str, Any]) -> Any:
    """Tile ``index`` of ``input`` reconstructed with ``plan``."""
    return _tlfr.reconstruct_tile(input, plan, index, **options)


def _tile_task(input: str, planned: Tuple[Any, Record], index: int, options: Dict[str, Any],
               stats: bool) -> Tuple[Any, Record]:
    """One tile's task: its part and its record."""
    clock = _Clock()
    plan = planned[0]
    part = _tile_part(input, plan, index, options)
    record = {"task": "tile", "tile": index, "window": part.tile, "input": input,
              **clock.record(), "samples_read": part.samples_read}
    if stats:
        record["stats"] = part.stats
    return part, record


def _assemble_task(planned: Tuple[Any, Record], tiles: List[Tuple[Any, Record]], output: str,
                   options: Dict[str, Any], exposure: float) -> List[Record]:
    """The final task: the parts assembled into the image written to ``output``; the records
    of the plan, every tile and itself."""
    clock = _Clock()
    plan, plan_record = planned
    image = _tlfr.assemble_tiles(plan, [part for part, _ in tiles], **options)
    _tlfr.write_image(output, image, exposure=exposure)
    record = {"task": "assemble", "output": output, **clock.record(), "samples_read": 0}
    return [plan_record] + [r for _, r in tiles] + [record]


def reconstruct_frames(inputs: Sequence[_Path], outputs: Sequence[_Path], client=None, *,
                       retries: int = DEFAULT_RETRIES, exposure: float = 0.0,
                       **options: Any) -> List[Record]:
    """Reconstructs every sample buffer of ``inputs`` (``.bin``, ``.txt`` or ``.tlfr``) into
    the image of the same place in ``outputs`` (``.exr``, ``.pfm`` or ``.png``, as
    ``tlfr reconstruct -o`` writes them; ``exposure`` in stops for PNG), one Dask task per
    frame; each frame's image is ``tlfr.reconstruct(tlfr.load(input), **options)``.

    ``options`` are those of :func:`tlfr.reconstruct` (``rps``, ``method``, ``seed``,
    ``threads``, ``box_blend``, ``focus_distance``, ``aperture``, ``tent_radius``, ``device``,
    ``denoise``); ``threads=None`` (the default) reconstructs each frame on one thread, the
    workers' threads being the parallelism; ``stats=True`` adds each frame's stats to its
    record. ``client``: see the module. A task that raises runs again up to ``retries`` times
    (Dask's ``retries=``); one whose worker dies is given to another worker by the scheduler
    (up to ``distributed.scheduler.allowed-failures`` times, 3 by default).

    Returns one record per frame, in order: ``task`` ("frame"), ``frame`` (its index),
    ``input``, ``output``, ``worker`` (the worker's address), ``seconds`` (wall time inside
    the task), ``cpu_seconds`` (the worker process's CPU time meanwhile), ``samples_read``. A frame that fails raises once every frame is done, its error naming
    the frame and its file.
    """
    inputs = [os.fspath(p) for p in inputs]
    outputs = [os.fspath(p) for p in outputs]
    if len(inputs) != len(outputs):
        raise ValueError(f"{len(inputs)} inputs but {len(outputs)} outputs: one output per input")
    written = set()
    for output in outputs:
        _check_output(output)
        if os.path.abspath(output) in written:
            raise ValueError(f"{output}: written by two frames")
        written.add(os.path.abspath(output))
    chosen, stats = _checked_options("reconstruct_frames", options)
    run = uuid.uuid4().hex[:12]
    with _client_for(client) as dask_client:
        futures = [
            dask_client.submit(_frame_task, i, input, output, chosen, exposure, stats,
                               key=_key("frame", i, run), retries=retries, pure=False)
            for i, (input, output) in enumerate(zip(inputs, outputs))
        ]
        return _results(futures, [(f"frame {i}", p) for i, p in enumerate(inputs)])


def reconstruct_tiled(input: _Path, output: _Path, client=None, tile: int = 512, *,
                      retries: int = DEFAULT_RETRIES, exposure: float = 0.0,
                      **options: Any) -> List[Record]:
    """Reconstructs the ``.tlfr`` buffer ``input`` into the image ``output`` (``.exr``,
    ``.pfm`` or ``.png``) tile by tile on the cluster: a first task plans the tiles (one pass
    over the samples, :func:`tlfr.plan_tiles`), then one task per tile of ``tile`` pixels (a
    multiple of 16) reconstructs it from its own samples and its guard band's alone, read
    through the file's spatial index (:func:`tlfr.reconstruct_tile`), and a final task
    assembles the parts and writes ``output`` (:func:`tlfr.assemble_tiles`). The image is
    ``tlfr.reconstruct(tlfr.load(input), **options)`` bit for bit.

    ``options`` are those of :func:`tlfr.reconstruct` that hold tile by tile (``rps``,
    ``seed``, ``threads``, ``box_blend``, ``stats``); ``method`` other than "tlfr",
    refocusing, a GPU ``device`` and ``denoise`` raise ``ValueError``. ``threads``, ``stats``,
    ``retries`` and ``client`` are as for :func:`reconstruct_frames`; a part lost with its
    worker before the assembly is reconstructed again.

    Returns the records of the plan (``task`` "plan"), each tile (``task`` "tile", ``tile``
    its index, ``window`` its ``(x, y, width, height)``) and the assembly (``task``
    "assemble"), each with ``worker``, ``seconds``, ``cpu_seconds`` and ``samples_read``.
    """
    input, output = os.fspath(input), os.fspath(output)
    _check_output(output)
    chosen, stats = _checked_options("reconstruct_tiled", options)
    if chosen.pop("denoise", None) is not None:
        raise ValueError(f"{input}: cannot reconstruct tile by tile with denoise (OIDN filters "
                         "the whole image)")
    try:
        _tlfr.check_tile_options(**chosen)
    except ValueError as error:
        raise ValueError(f"{input}: {error}") from None
    run = uuid.uuid4().hex[:12]
    with _client_for(client) as dask_client:
        planned = dask_client.submit(_plan_task, input, tile, output, key=_key("plan", 0, run),
                                     retries=retries, pure=False)
        plan, _ = _results([planned], [("tile plan", input)])[0]
        tiles = [
            dask_client.submit(_tile_task, input, planned, i, chosen, stats,
                               key=_key("tile", i, run), retries=retries, pure=False,
                               priority=_pixels_read(plan, window))
            for i, window in enumerate(plan.tiles)
        ]
        assembled = dask_client.submit(_assemble_task, planned, tiles, output, chosen, exposure,
                                       key=_key("assemble", 0, run), retries=retries,
                                       pure=False)
        _results(tiles, [(f"tile {i} {window}", input) for i, window in enumerate(plan.tiles)])
        return _results([assembled], [("assembly", output)])[0]

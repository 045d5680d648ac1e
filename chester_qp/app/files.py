"""How chester_qp writes files: whole or not at all, under names no file chooses.

One file
--------
Every file the application writes (a run's log, ``summary.json``, the figures, the
video) is written through :func:`atomic_path`: to a temporary file in the same folder,
which takes the file's name (:func:`os.replace`, atomic) only once it is complete and
on disk. Interrupted (Ctrl-C, a full disk, an error while rendering), the temporary
file is removed and the file of that name, if there was one, is left as it was. A
process killed outright (``SIGKILL``, a power cut) may leave a hidden
``.NAME-PID-….tmp.SUFFIX`` file or ``.chester-qp-PID-….partial`` staging folder
behind; it never leaves a partial file under the real name. The temporaries carry
their writer's process id, and the next :class:`OutputFolder` opened on that folder
removes those whose writer is no longer running on this machine
(:func:`remove_leftovers`); a live writer's are never touched.

A run's files
-------------
``chester-qp run`` and ``compare`` write several files into one folder, and these
must belong to one run. :class:`OutputFolder` writes them all into a hidden staging
folder inside it, and moves them into place together once every one is complete,
``summary.json`` last. ``summary.json`` records the run: ``"run": {"id": …, "files":
{name: sha256}}`` in the summary of every run it holds; :func:`check_outputs` checks
that the files beside it are those. Before the new files move in, the files the
previous ``summary.json`` of the folder recorded are removed (a video of an earlier
``--video`` run, the log of a mode no longer compared); nothing else in the folder is
touched. So a folder holds either the previous run's files, untouched (interrupted
while running or writing), or the new run's, never a mix: a Ctrl-C during the move
itself is held until it is over.

Names
-----
A scenario's name becomes the name of its output folder and video, so names read
from files are checked by :func:`check_plain_name`: letters, digits, ``_``, ``-``
and ``.``, starting with a letter or digit (so never a path, ``..`` or a hidden
file), at most 64 characters.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
import shutil
import signal
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError

__all__ = [
    "PLAIN_NAME",
    "SUMMARY_FILE",
    "OutputFolder",
    "atomic_path",
    "check_outputs",
    "check_plain_name",
    "file_sha256",
    "is_plain_name",
    "remove_leftovers",
    "writable_folder",
    "write_json",
]

#: What a name read from a file may be (it becomes a file or folder name).
PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
#: The allowed characters, as messages state them.
PLAIN_NAME_RULE = (
    "letters, digits, '_', '-' and '.', starting with a letter or digit, at most 64 characters"
)
#: The file of an output folder that records its run.
SUMMARY_FILE = "summary.json"


def is_plain_name(name: object) -> bool:
    """Whether ``name`` is a :data:`PLAIN_NAME`: safe as a file name, never a path."""
    return isinstance(name, str) and PLAIN_NAME.fullmatch(name) is not None


def check_plain_name(name: object, what: str) -> str:
    """``name`` if it is a :data:`PLAIN_NAME`, else :class:`~chester_qp.InvalidInputError`.

    Parameters
    ----------
    name
        The name.
    what
        How the message names it (``"the log's scenario name"``).
    """
    if not is_plain_name(name):
        raise InvalidInputError(
            f"{what} {name!r} is not a plain name: it names output files, so it may only "
            f"have {PLAIN_NAME_RULE}"
        )
    return str(name)


def _temporary_name(path: Path) -> Path:
    """A hidden name beside ``path``, with its suffix (writers choose formats by it) and
    the writer's process id (so that :func:`remove_leftovers` can tell it is gone)."""
    return path.with_name(f".{path.stem}-{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")


# The temporaries of atomic_path and OutputFolder, with their writer's pid.
_LEFTOVER = re.compile(
    r"^\.(?:.+-(?P<file>\d+)-[0-9a-f]{8}\.tmp.*|chester-qp-(?P<run>\d+)-[0-9a-f]{16}\.partial)$"
)


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists on this machine (one we may not signal counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def remove_leftovers(folder: str | Path) -> list[Path]:
    """Remove the temporaries that killed writers left in ``folder``.

    Only the hidden files of :func:`atomic_path` and the staging folders of
    :class:`OutputFolder` are considered, and of those only the ones whose writer's
    process is no longer running here; anything else in ``folder`` is left alone.

    Returns
    -------
    list of Path
        What was removed.
    """
    removed: list[Path] = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _LEFTOVER.match(entry.name)
        if match is None or _running(int(match.group("file") or match.group("run"))):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


def _fsync(path: Path) -> None:
    """Put the file's contents on disk, so that a crash after the rename cannot leave
    an empty file under the real name."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary file to write ``path``'s contents to, moved onto ``path`` when complete.

    The temporary file is created (empty, with the permissions a new file gets) in
    ``path``'s folder, which is created if missing; the body of the ``with`` writes
    it by name. When the body ends without an exception the file is synced to disk and
    replaces ``path`` atomically; on any exception (``KeyboardInterrupt`` included) it
    is removed and ``path`` stays as it was.

    Examples
    --------
    >>> with atomic_path("runs/skate/joints.png") as tmp:  # doctest: +SKIP
    ...     figure.savefig(tmp)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = _temporary_name(path)
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            break
        except FileExistsError:  # pragma: no cover - 32 random bits met another file
            continue
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's contents, in hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def writable_folder(folder: str | Path, what: str = "output folder") -> Path:
    """``folder``, created if missing, once a file could be made in it; else
    :class:`~chester_qp.InvalidInputError` naming it (checked before any long work)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = _temporary_name(folder / "write-check")
        os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
        probe.unlink()
    except OSError as error:
        raise InvalidInputError(
            f"{what} {str(folder)!r} cannot be written to: {error.strerror or error}"
        ) from None
    return folder


def _recorded_runs(summary: Any) -> list[Mapping[str, Any]]:
    """The ``"run"`` records of a summary file's contents: its own, or those of the
    runs it holds by label (``compare``)."""
    if not isinstance(summary, Mapping):
        return []
    if isinstance(summary.get("run"), Mapping):
        return [summary["run"]]
    return [s["run"] for s in summary.values() if isinstance(s, Mapping) and "run" in s]


def _recorded_files(path: Path) -> dict[str, str]:
    """``{name: sha256}`` of the files a summary file records (none if unreadable)."""
    try:
        summary = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        return {}
    files: dict[str, str] = {}
    for run in _recorded_runs(summary):
        recorded = run.get("files")
        if isinstance(recorded, Mapping):
            files.update({n: str(d) for n, d in recorded.items() if is_plain_name(n)})
    return files


def check_outputs(folder: str | Path) -> dict[str, Path]:
    """Check that the files ``summary.json`` records are the ones beside it.

    Parameters
    ----------
    folder
        A folder written by ``chester-qp run`` or ``compare``.

    Returns
    -------
    dict
        ``{name: path}`` of every file of the run.

    Raises
    ------
    InvalidInputError
        No readable ``summary.json``, one that records no run, or a recorded file
        missing or with other contents (it belongs to another run).
    """
    folder = Path(folder)
    summary_path = folder / SUMMARY_FILE
    try:
        summary = json.loads(summary_path.read_text("utf-8"))
    except (OSError, ValueError) as error:
        raise InvalidInputError(f"{summary_path}: cannot be read: {error}") from None
    runs = _recorded_runs(summary)
    if not runs:
        raise InvalidInputError(f"{summary_path}: records no run (no 'run' entry)")
    found = {}
    for run in runs:
        for name, digest in dict(run.get("files", {})).items():
            path = folder / check_plain_name(name, f"{summary_path}: the file")
            if not path.is_file():
                raise InvalidInputError(
                    f"{path}: missing, but {summary_path} records it for run {run.get('id')}"
                )
            if file_sha256(path) != digest:
                raise InvalidInputError(
                    f"{path}: not the file {summary_path} records for run {run.get('id')} "
                    "(other contents): it belongs to another run"
                )
            found[name] = path
    return found


@contextmanager
def _interrupts_held() -> Iterator[None]:
    """Hold a Ctrl-C (SIGINT) that comes in the body until the body is over, in the
    main thread (elsewhere signals do not reach Python code)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: caught.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            if callable(previous):
                previous(signal.SIGINT, None)
            elif previous == signal.SIG_DFL:
                os.kill(os.getpid(), signal.SIGINT)


class OutputFolder:
    """The files of one run, written apart and moved into a folder together.

    Parameters
    ----------
    folder
        Where the files go; created if missing. Entering the ``with`` block checks
        that it can be written to (an :class:`~chester_qp.InvalidInputError` naming
        it, before any long work) and makes the hidden staging folder.

    Examples
    --------
    >>> with OutputFolder("runs/skate") as out:  # doctest: +SKIP
    ...     rollout = scenario.run()
    ...     files = [rollout.save(out.staging / "log.npz")]
    ...     files += save_figures(rollout, out.staging)
    ...     written = out.commit(files, rollout.summary())

    Leaving the block removes the staging folder and whatever is still in it, so an
    interrupted run changes nothing in ``folder``.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.run_id = secrets.token_hex(8)
        self.staging = self.folder / f".chester-qp-{os.getpid()}-{self.run_id}.partial"

    def __enter__(self) -> OutputFolder:
        writable_folder(self.folder)
        remove_leftovers(self.folder)  # what a killed run left here
        self.staging.mkdir()
        return self

    def __exit__(self, *exc: object) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)

    def commit(
        self, files: Sequence[Path], summary: Mapping[str, Any], labelled: bool = False
    ) -> list[Path]:
        """Write ``summary.json`` and move it and ``files`` into the folder.

        Parameters
        ----------
        files
            Files written into :attr:`staging`, in the order to report them.
        summary
            The run's summary (:meth:`~chester_qp.Rollout.summary`), or with
            ``labelled`` a ``{label: summary}`` of several runs; each gets the
            ``"run"`` record (this run's id and the files' SHA-256).

        Returns
        -------
        list of Path
            ``summary.json`` and the files, where they now are.
        """
        names = []
        for path in files:
            path = Path(path)
            if path.parent != self.staging or not path.is_file():
                raise InvalidInputError(f"{path} was not written into {self.staging}")
            names.append(check_plain_name(path.name, "an output file's name"))
        record = {"id": self.run_id, "files": {n: file_sha256(self.staging / n) for n in names}}
        if labelled:
            recorded: Mapping[str, Any] = {
                label: {**run, "run": record} for label, run in summary.items()
            }
        else:
            recorded = {**summary, "run": record}
        write_json(recorded, self.staging / SUMMARY_FILE)
        with _interrupts_held():
            target = self.folder / SUMMARY_FILE
            stale = set(_recorded_files(target)) - set(names)
            target.unlink(missing_ok=True)  # no summary.json while the files change
            for name in sorted(stale):
                (self.folder / name).unlink(missing_ok=True)
            for name in names:
                os.replace(self.staging / name, self.folder / name)
            os.replace(self.staging / SUMMARY_FILE, target)
        return [target, *(self.folder / n for n in names)]


def _strict(value: Any) -> Any:
    """``value`` with non-finite floats as the strings ``"inf"``, ``"-inf"``, ``"nan"``
    (strict JSON has no such numbers; :func:`float` reads these strings back)."""
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Mapping):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def write_json(value: Any, path: str | Path) -> Path:
    """Write ``value`` to ``path`` as strict, indented JSON, whole or absent (see
    :func:`atomic_path`); non-finite numbers as the strings ``"inf"``, ``"-inf"``
    and ``"nan"``. Returns the path written."""
    path = Path(path)
    text = json.dumps(_strict(value), indent=2, allow_nan=False) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text, "utf-8")
    return path

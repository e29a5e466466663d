"""What the commands write, and how: whole files, one set per run, strict JSON.

- :class:`RunOutputs`: the result files of one ``vislam run`` in its ``--out`` folder. The
  folder is checked (by creating and removing a probe file) before the computation starts;
  each file is written to a temporary name beside its final one (:mod:`vislam_lib.data.atomic`)
  and, once all are written, renamed into place, with an interrupt held back during the
  renames; the manifest :data:`MANIFEST`, written last, names the files and the command.
  Files that an earlier run listed in its manifest and this run does not write (a SLAM run's
  ``map.npz`` after a dead-reckoning run) are then removed; no other file is ever touched.
- :class:`OutputError`: an output folder or file that cannot be written (exit status 4).
- :func:`strict_json`: JSON without ``NaN``/``Infinity`` (``allow_nan=False``); an undefined
  figure is ``null`` with a ``<name>_reason`` beside it (:func:`nulls_for_undefined`).
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
from collections.abc import Callable
from pathlib import Path

from ..data.atomic import discard, fsync_file, new_temp, publish

__all__ = ["MANIFEST", "RUN_FILES", "OutputError", "RunOutputs", "check_output_file",
           "nulls_for_undefined", "strict_json", "sigint_held"]

MANIFEST = "vislam-run.json"
"""The manifest of a run's folder: ``{"written_by", "command", "files"}``, written last."""

RUN_FILES = ("trajectory.tum", "trajectory.kitti", "ground_truth.tum", "ground_truth.kitti",
             "map.npz", "trajectory.png", "map.png",
             "slam.png", "summary.json")
"""Every file ``vislam run`` can write; only these names are ever removed from a folder."""


class OutputError(OSError):
    """An output folder or file cannot be written (a file where a folder should be, no
    permission, a full disk). The command line exits with status 4."""


def _why(err: OSError) -> str:
    return err.strerror or str(err) or type(err).__name__


# ---------------------------------------------------------------- strict JSON
def nulls_for_undefined(d: dict, reasons: dict | None = None) -> dict:
    """A copy of ``d`` (nested dicts too) in which each non-finite float is ``None``, with a
    ``<key>_reason`` entry beside it: ``reasons[key]`` (a nested dict's reasons are in a
    nested dict of ``reasons``) or a generic text; a value that is already ``None`` gets
    ``reasons[key]`` when there is one. A list with non-finite entries gets ``None`` for them
    and one ``<key>_reason``."""
    reasons = reasons or {}
    out: dict = {}
    for key, value in d.items():
        why = reasons.get(key)
        if isinstance(value, dict):
            out[key] = nulls_for_undefined(value, why if isinstance(why, dict) else {})
        elif isinstance(value, list | tuple):
            out[key] = [None if _undefined(v) else v for v in value]
            bad = [v for v in value if _undefined(v)]
            if bad:
                out[f"{key}_reason"] = why if isinstance(why, str) else _generic(bad[0])
        elif _undefined(value):
            out[key] = None
            out[f"{key}_reason"] = why if isinstance(why, str) else _generic(value)
        elif value is None and isinstance(why, str):  # undefined upstream already
            out[key] = None
            out[f"{key}_reason"] = why
        else:
            out[key] = value
    return out


def _undefined(v) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


def _generic(v: float) -> str:
    return "undefined (NaN)" if math.isnan(v) else f"not a finite number ({v}: an overflow)"


def strict_json(obj, **kwargs) -> str:
    """``json.dumps`` with ``allow_nan=False``: a NaN or infinity left over raises."""
    return json.dumps(obj, allow_nan=False, **kwargs)


# ---------------------------------------------------------------- interrupts
@contextlib.contextmanager
def sigint_held():
    """Hold back SIGINT (Ctrl-C) for the length of the block: an interrupt that arrives
    meanwhile is raised as ``KeyboardInterrupt`` when the block is done. Off the main
    thread (where Python cannot set handlers) the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        if callable(previous):
            previous(signal.SIGINT, None)  # the default handler raises KeyboardInterrupt
        elif previous != signal.SIG_IGN:
            raise KeyboardInterrupt


# ---------------------------------------------------------------- one output file
def check_output_file(path, flag: str = "--out") -> Path:
    """Check, before the work starts, that the file ``path`` can be written: its folder
    exists and takes a new file (a probe file is created and removed), and ``path`` is no
    folder. Raises :class:`OutputError` naming the flag."""
    path = Path(path)
    if not str(path).strip() or path.name in ("", ".", ".."):
        raise OutputError(f"{flag} {str(path)!r}: expected a file name")
    folder = path.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise OutputError(f"{flag} {path}: its folder {folder} {what}")
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a folder; expected a file name")
    try:
        discard(new_temp(path))
    except OSError as err:
        raise OutputError(f"{flag} {path}: cannot write into {folder} ({_why(err)})") from None
    return path


# ---------------------------------------------------------------- the files of one run
class RunOutputs:
    """The result files of one run in folder ``out`` (see the module's docstring).

    >>> import tempfile
    >>> outs = RunOutputs(tempfile.mkdtemp(), ["vislam", "run"])
    >>> outs.prepare(["summary.json"])
    >>> outs.stage("summary.json", lambda p: p.write_text("{}"))
    >>> sorted(outs.commit()["files"])
    ['summary.json']
    """

    def __init__(self, out, command=None):
        self.out = Path(out)
        self.command = [str(c) for c in (command or [])]
        self._staged: dict[str, Path] = {}
        self._created: list[Path] = []

    # ------------------------------------------------------------ before the work
    def prepare(self, names) -> None:
        """Make sure the folder can take ``names`` (and the manifest) before any work:
        creates it if needed, writes and removes a probe file, refuses a name that is a
        folder there. Raises :class:`OutputError`."""
        out = self.out
        if not str(out).strip():
            raise OutputError("--out '': expected a folder name")
        if out.exists() and not out.is_dir():
            raise OutputError(f"--out {out}: exists and is not a folder")
        missing, p = [], out
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        if not p.is_dir():
            raise OutputError(f"--out {out}: {p} is not a folder")
        try:
            for d in reversed(missing):
                d.mkdir()
                self._created.append(d)
        except OSError as err:
            self._remove_created()
            raise OutputError(f"--out {out}: cannot create the folder ({_why(err)})") from None
        try:
            discard(new_temp(out / MANIFEST))
        except OSError as err:
            self._remove_created()
            raise OutputError(f"--out {out}: cannot write into this folder ({_why(err)})"
                              ) from None
        for name in [*names, MANIFEST]:
            if (out / name).is_dir():
                self._remove_created()
                raise OutputError(f"--out {out}: {name} there is a folder; a result file "
                                  "cannot replace it (remove or rename it)")

    # ------------------------------------------------------------ the work's files
    def stage(self, name: str, write: Callable[[Path], object]) -> None:
        """Write result ``name`` with ``write(path)`` to a temporary file beside its final
        name (renamed into place by :meth:`commit`)."""
        final = self.out / name
        try:
            tmp = new_temp(final)
        except OSError as err:
            raise OutputError(f"{final}: cannot write it ({_why(err)})") from None
        self._staged[name] = tmp
        try:
            write(tmp)
            fsync_file(tmp)
        except OSError as err:
            raise OutputError(f"{final}: cannot write it ({_why(err)})") from None

    def previous_files(self) -> list[str]:
        """The result files an earlier run listed in this folder's manifest (only names of
        :data:`RUN_FILES`; a missing or unreadable manifest lists none)."""
        try:
            data = json.loads((self.out / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return []
        files = data.get("files") if isinstance(data, dict) else None
        if not isinstance(files, list):
            return []
        return [f for f in files if isinstance(f, str) and f in RUN_FILES]

    def commit(self) -> dict:
        """Rename every staged file into place (SIGINT held back meanwhile), write the
        manifest, then remove the files of an earlier run that this one did not write.
        Returns the manifest."""
        names = list(self._staged)
        manifest = {"written_by": "vislam run", "command": self.command, "files": names}
        text = strict_json(manifest, indent=2) + "\n"
        try:
            with sigint_held():
                stale = [f for f in self.previous_files() if f not in self._staged]
                for name, tmp in list(self._staged.items()):
                    publish(tmp, self.out / name, sync=False)
                    del self._staged[name]
                tmp = new_temp(self.out / MANIFEST)
                try:
                    tmp.write_text(text, encoding="utf-8")
                    publish(tmp, self.out / MANIFEST)
                except BaseException:
                    discard(tmp)
                    raise
                for name in stale:
                    p = self.out / name
                    if p.is_file() or p.is_symlink():
                        with contextlib.suppress(FileNotFoundError):
                            p.unlink()
        except OSError as err:
            raise OutputError(f"--out {self.out}: cannot put the results in place "
                              f"({_why(err)})") from None
        self._created = []
        return manifest

    def abort(self) -> None:
        """Remove the staged temporary files (and a folder :meth:`prepare` made, if it is
        still empty): the folder is as it was before the run."""
        for tmp in self._staged.values():
            discard(tmp)
        self._staged.clear()
        self._remove_created()

    def _remove_created(self) -> None:
        for d in reversed(self._created):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty
        self._created = []

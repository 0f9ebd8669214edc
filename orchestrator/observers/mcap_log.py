"""MCAP logger: every exchanged signal of every window, as JSON with JSON-Schema channels, in
a zstd-compressed, indexed MCAP file. The blocks are also written as Foxglove SceneUpdate line
loops (x -> x, y -> z, so Foxglove's 3D panel shows the section upright).

The file is finished by `finish()`, which the runner calls however the run ends; a window is
written only once it is accepted, so the file holds exactly the completed windows. It is
written as PATH.partial and renamed to PATH when finished, so a PATH always holds a finished
log (and an older run's PATH stays until then). Chunk and data-section CRCs are written, so
readback detects damage. Space for the end of the log is held in reserve (LogFile): should the
disk fill up, the reserve is released, the log is finished with every accepted window, and the
next `window()` raises LogFull, which ends the run as a failure.

By default the encoding and writing run in a child process (`mcap_writer`), fed with packed
window records through a pipe: the orchestrator's cost per window is a msgpack and, now and
then, a pipe write; JSON encoding and zstd run at idle priority on another core. Frames are
handed over in batches (64 KiB or 0.25 s) without waiting for the writer (up to 64 MiB queued);
`finish()` hands over the rest and waits. The child ignores Ctrl-C and, should the
orchestrator be killed outright (SIGKILL) without calling `finish()`, finishes the file on its
own at end of input, holding the windows it had been handed.
"""

from __future__ import annotations

import errno
from pathlib import Path

from orchestrator.observers.base import RunInfo, RunStatus
from orchestrator.observers.mcap_encode import (
    LogFile,
    LogFull,
    McapEncoder,
    partial_path,
    scene_message,
    status_message,
)
from orchestrator.record import WindowRecord


class McapLogger:
    """Observer writing run.mcap (via run.mcap.partial), in a child process unless
    `background` is False; `blocks_every` thins the Foxglove block stream."""

    def __init__(self, path: str | Path, blocks_every: int = 1, background: bool = True) -> None:
        self.path = Path(path)
        self.blocks_every = max(1, blocks_every)
        self.background = background
        self._enc: McapEncoder | None = None
        self._f: LogFile | None = None
        self._child = None
        if background:  # start the writer now: it imports while the units set up
            from orchestrator.observers.mcap_writer import WriterProcess

            self._child = WriterProcess(self.path, self.blocks_every)

    def start(self, info: RunInfo) -> None:
        msg = scene_message(info)
        if self._child is not None:
            self._child.wait_ready()
            self._child.send(("scene", msg))
            return
        self._f = LogFile(self.path)
        self._enc = McapEncoder(self._f, self.blocks_every)
        self._enc.scene(msg)

    def _full(self) -> bool:
        if self._child is not None:
            return self._child.disk_full
        return self._f is not None and self._f.full

    def window(self, rec: WindowRecord) -> None:
        if self._full():  # the windows before this one are in the log; end the run here
            raise LogFull(errno.ENOSPC, f"disk full: {self.path} holds the windows before "
                          f"window {rec.index} and is finished; free some space and run again")
        if self._child is not None:
            from orchestrator.observers.mcap_writer import pack_record

            self._child.send(("window", pack_record(rec)))
        elif self._enc is not None:
            self._enc.window(rec)

    def abort(self) -> None:
        """The run never started: stop the writer and remove what it wrote (PATH.partial; an
        older run's PATH is not touched)."""
        if self._child is not None:
            child, self._child = self._child, None
            child.abort()
        if self._f is not None:
            self._f.discard()
            self._f = None
        partial_path(self.path).unlink(missing_ok=True)
        self.path.with_name(self.path.name + ".reserve").unlink(missing_ok=True)

    def finish(self, status: RunStatus) -> None:
        if self._child is not None:
            child, self._child = self._child, None
            child.finish(status_message(status))
            return
        if self._enc is None:
            return
        assert self._f is not None
        try:
            self._enc.finish(status_message(status))
        except OSError:
            self._f.close(keep_partial=True)
            raise
        finally:
            self._enc = None
        self._f.close()

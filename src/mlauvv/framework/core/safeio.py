"""Safe outputs and graceful interrupts, shared by every command that writes a file.

Rules (issue #14):

- An output is written to a temporary file beside its target (``.NAME.PID.part``), flushed and
  fsynced, and renamed over the target only when it is complete, so a failure, a crash or an
  interrupt never destroys what was at the target before.
- An existing output is replaced only with ``force``; an output that is one of the run's inputs,
  or another output of the same run, is refused before any work (:func:`check_outputs`).
- Two processes cannot claim one output: a create-exclusive ``NAME.lock`` beside it holds the
  claiming process id; a lock whose process is gone (killed) is taken over.
- SIGINT / SIGTERM inside :func:`graceful_interrupts` only set a flag: the frame loop finishes
  the frame it is on, the output is closed readable and kept (see :meth:`AtomicOutput.keep`),
  and the command raises :class:`Interrupted`, printed as one line, exit ``128 + signal``. A
  second signal stops at once (``KeyboardInterrupt``), still closing what is open.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import threading
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from mlauvv.errors import ConfigError, DataError, MlauvvError

__all__ = [
    "AtomicOutput",
    "Interrupted",
    "OrphanedOutputWarning",
    "OutputLockedError",
    "Terminated",
    "atomic_path",
    "check_outputs",
    "claim_outputs",
    "disk_error",
    "graceful_interrupts",
    "interrupt_signal",
    "partial_path",
    "signal_name",
    "terminate_cleanly",
]


class OrphanedOutputWarning(UserWarning):
    """A killed run left a partial output beside the target (kept, never overwritten)."""


class OutputLockedError(DataError):
    """Another running process has claimed the same output file."""


class Interrupted(MlauvvError):
    """The run was stopped by SIGINT/SIGTERM after a complete frame; ``kept`` says what remains."""

    def __init__(self, signum: int, kept: str):
        self.signum, self.kept = int(signum), kept
        super().__init__(f"interrupted by {signal_name(signum)}: {kept}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class Terminated(BaseException):
    """SIGTERM outside a frame loop: unwinds like Ctrl-C (outputs closed), exit 143."""


@contextlib.contextmanager
def terminate_cleanly() -> Iterator[None]:
    """SIGTERM unwinds the stack (``finally`` and context managers run) while inside."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        raise Terminated(signum)

    saved = signal.getsignal(signal.SIGTERM)
    if saved in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        if saved in (signal.SIG_DFL, None):
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


# ------------------------------------------------------------------ checks up front


def _key(p: Path) -> Path:
    return Path(os.path.realpath(p))


def check_outputs(
    outputs: Mapping[str, str | Path | None],
    *,
    inputs: Iterable[str | Path | None] = (),
    force: bool = False,
) -> None:
    """Refuse, before any work, outputs that would clobber something.

    ``outputs`` maps an option name (``"--out"``) to its path (None: not written). Refused: an
    output that is an input (same real path or same file through a link), two outputs on one
    path, a folder where a file goes, and an existing file without ``force``.
    """
    ins: dict[Path, Path] = {}
    for p in inputs:
        if p is not None:
            ins[_key(Path(p))] = Path(p)
    seen: dict[Path, str] = {}
    for option, raw in outputs.items():
        if raw is None:
            continue
        p = Path(raw)
        k = _key(p)
        hit = ins.get(k)
        if hit is None and p.exists():
            hit = next((q for q in ins.values() if q.exists() and _same(p, q)), None)
        if hit is not None:
            raise ConfigError(
                f"{option} {p} is one of this run's inputs ({hit}); choose another path"
            )
        if k in seen:
            raise ConfigError(f"{option} {p} is also {seen[k]}; two outputs cannot share a file")
        seen[k] = f"{option}"
        if p.is_dir():
            raise ConfigError(f"{option} {p} is a folder; give a file path")
        if p.exists() and not force:
            raise ConfigError(f"{option} {p} exists; pass --force to replace it")


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


# ------------------------------------------------------------------ locks

kept: list[Path] = []
"""Outputs kept partial by :meth:`AtomicOutput.keep` in this process (for the CLI's last line)."""
_held: dict[Path, int] = {}  # real path of a lock file -> claims by this process
_held_guard = threading.Lock()


def _lock_path(target: Path) -> Path:
    return target.with_name(target.name + ".lock")


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _acquire(target: Path) -> Path:
    lock = _lock_path(target)
    key = _key(lock)
    with _held_guard:
        if key in _held:
            _held[key] += 1
            return lock
        lock.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(3):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid = int(lock.read_text().strip() or "0")
                except (OSError, ValueError):
                    pid = 0
                if pid == os.getpid() or not _pid_alive(pid):
                    # Left by a killed run (or a crashed write of the pid): take it over, and
                    # say where that run's partial output is (it reads back to its last frame).
                    orphan = target.with_name(f".{target.name}.{pid}.part")
                    if pid != os.getpid() and orphan.exists():
                        warnings.warn(
                            f"{target}: a run (process {pid}) was killed while writing it; its "
                            f"partial output is kept as {orphan}",
                            OrphanedOutputWarning,
                            stacklevel=3,
                        )
                    lock.unlink(missing_ok=True)
                    continue
                raise OutputLockedError(
                    f"{target} is being written by another run (process {pid}; lock {lock}); "
                    "wait for it or choose another path",
                    path=target,
                ) from None
            with os.fdopen(fd, "w") as fh:
                fh.write(str(os.getpid()))
            _held[key] = 1
            return lock
    raise OutputLockedError(f"{target}: cannot take the lock {lock}", path=target)


def _release(target: Path) -> None:
    lock = _lock_path(target)
    key = _key(lock)
    with _held_guard:
        n = _held.get(key, 0)
        if n > 1:
            _held[key] = n - 1
            return
        _held.pop(key, None)
    lock.unlink(missing_ok=True)


@contextlib.contextmanager
def claim_outputs(paths: Iterable[str | Path | None]) -> Iterator[None]:
    """Hold the locks of ``paths`` (None skipped) for the whole command."""
    taken: list[Path] = []
    try:
        for p in paths:
            if p is not None:
                _acquire(Path(p))
                taken.append(Path(p))
        yield
    finally:
        for p in reversed(taken):
            _release(p)


# ------------------------------------------------------------------ the temporary file


def partial_path(target: str | Path) -> Path:
    """Where an interrupted run's output goes when the target already held a file."""
    t = Path(target)
    return t.with_name(f"{t.stem}.interrupted{t.suffix}")


class AtomicOutput:
    """One output file written to ``tmp`` beside ``target`` and renamed into place.

    ``commit()`` when complete; ``keep()`` after an interrupt (the partial output goes to the
    target if nothing was there, else to :func:`partial_path`; returns where); ``discard()``
    after a failure (the target is untouched). Holds the target's lock meanwhile.
    """

    def __init__(self, target: str | Path):
        self.target = Path(target)
        if self.target.is_dir():
            raise ConfigError(f"{self.target} is a folder; give a file path")
        self.target.parent.mkdir(parents=True, exist_ok=True)
        _acquire(self.target)
        self.tmp = self.target.with_name(f".{self.target.name}.{os.getpid()}.part")
        self._done = False

    def _finish(self, dest: Path, *, partial: bool = False) -> Path:
        if self._done:
            return dest
        self._done = True
        try:
            if self.tmp.exists():
                with open(self.tmp, "rb+") as fh:
                    os.fsync(fh.fileno())
                os.replace(self.tmp, dest)
                _fsync_dir(dest.parent)
        except OSError as exc:  # the disk filled up at the last moment: the target stays
            if not partial:  # an incomplete output is of no use; an interrupted one may be
                self.tmp.unlink(missing_ok=True)
            err = disk_error(exc, dest)
            if err is exc:
                raise
            raise err from exc
        finally:
            _release(self.target)
        return dest

    def commit(self) -> Path:
        return self._finish(self.target)

    def keep(self) -> Path:
        dest = partial_path(self.target) if self.target.exists() else self.target
        kept.append(dest)
        return self._finish(dest, partial=True)

    def discard(self) -> None:
        if self._done:
            return
        self._done = True
        try:
            self.tmp.unlink(missing_ok=True)
        finally:
            _release(self.target)


DISK_ERRNOS = frozenset(
    getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS", "EIO") if hasattr(errno, n)
)
"""Errors of the disk rather than of the path: full, over quota, file too large, read-only, I/O."""


def disk_error(exc: OSError, target: Path) -> OSError | DataError:
    """``exc`` as a :class:`DataError` naming ``target`` when the disk refused the write.

    A failed ``write`` names no file (``exc.filename`` is None), and the temporary file it was
    writing is not what the user asked for; the message names the output and says that what was
    there before is untouched. Other errors are returned as they are.
    """
    if exc.errno is None or exc.errno not in DISK_ERRNOS:
        return exc
    before = " (what was there is untouched)" if target.exists() else ""
    return DataError(
        f"cannot write {target}: {exc.strerror or os.strerror(exc.errno)}; nothing was written"
        f"{before}",
        path=target,
    )


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot sync a folder; the rename is still atomic
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """A temporary path to write ``target`` through (for writers that take a path).

    Renamed into place when the block ends normally; removed, leaving the target as it was, when
    it raises.
    """
    out = AtomicOutput(target)
    try:
        yield out.tmp
    except OSError as exc:
        out.discard()
        err = disk_error(exc, out.target)
        if err is exc:
            raise
        raise err from exc
    except BaseException:
        out.discard()
        raise
    out.commit()


def staging_folder(target: str | Path) -> Path:
    """A fresh folder beside ``target`` to write a folder output into (see :func:`move_into`)."""
    t = Path(target)
    stage = t.parent / f".{t.name}.{os.getpid()}.part"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    return stage


def move_into(stage: Path, dest: Path, *, stale: Iterable[str] = (), last: str = "") -> None:
    """Move the files of ``stage`` into ``dest``, replacing those of the same name.

    Files of ``dest`` matching a ``stale`` glob (an old output's frames) go as well. Replaced
    files are first moved to a backup folder beside ``dest`` and removed only when every new
    file is in, and ``last`` (the manifest) is moved last, so a crash midway loses nothing.
    """
    stage, dest = Path(stage), Path(dest)
    if not dest.exists():
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage, dest)
        _fsync_dir(dest.parent)
        return
    new = sorted(
        (p.relative_to(stage) for p in stage.rglob("*") if p.is_file()),
        key=lambda r: str(r) == last,
    )
    old = {r for r in new if (dest / r).exists()}
    for pattern in stale:
        old |= {p.relative_to(dest) for p in dest.glob(pattern) if p.is_file()}
    backup = dest.parent / f".{dest.name}.{os.getpid()}.old"
    for r in sorted(old):
        (backup / r).parent.mkdir(parents=True, exist_ok=True)
        os.replace(dest / r, backup / r)
    for r in new:
        (dest / r).parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / r, dest / r)
    _fsync_dir(dest)
    shutil.rmtree(backup, ignore_errors=True)
    shutil.rmtree(stage, ignore_errors=True)


# ------------------------------------------------------------------ interrupts

_stop: dict[str, int | None] = {"signum": None}


def interrupt_signal() -> int | None:
    """The signal that asked the run to stop after the current frame (None: none did)."""
    return _stop["signum"]


@contextlib.contextmanager
def graceful_interrupts() -> Iterator[None]:
    """SIGINT/SIGTERM set :func:`interrupt_signal` instead of stopping mid-frame.

    A second signal raises ``KeyboardInterrupt`` so that a stuck frame can still be stopped.
    Outside the main thread (handlers cannot be set there) nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        if _stop["signum"] is not None:
            raise Terminated(signum) if signum == signal.SIGTERM else KeyboardInterrupt
        _stop["signum"] = signum

    saved = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    _stop["signum"] = None
    try:
        yield
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
        _stop["signum"] = None

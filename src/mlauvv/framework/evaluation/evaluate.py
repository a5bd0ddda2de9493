"""Rice's performance mapping: every pipeline on every frame of a flight -> ``PerformanceTable``.

The prior of frame ``i`` is its ground truth plus an offset drawn uniformly from the disk of
radius ``prior_offset_m``, from ``numpy.random.default_rng([seed, frame.index])``: the same
offset for every pipeline of that frame, and independent of how frames are batched. Work is
split into batches of frames that run serially, on a local ``ProcessPoolExecutor`` or on a Dask
cluster; rows are put back in (frame, pipeline) order, so the table is identical whatever the
parallelism (except ``runtime_ms`` and ``cpu_ms``, measured times).

Workers re-open the flight from a picklable :mod:`~mlauvv.datasets.flightsource` and keep it,
with the resolved pipelines and their cached reference edges, for all their batches.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np

from mlauvv.datasets.flightsource import FlightSource, source_of
from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.safeio import interrupt_signal
from mlauvv.framework.core.types import Flight, FrameRecord
from mlauvv.framework.evaluation.localize import DEFAULT_WINDOW_M, frame_priors
from mlauvv.framework.evaluation.performance import PerformanceTable
from mlauvv.framework.evaluation.pipeline import Pipeline, expand_pipelines

DEFAULT_PRIOR_OFFSET_M = 20.0
DASK_MIN_BATCH = 8
DASK_CONNECT_TIMEOUT_S = 30.0
"""How long to try reaching a ``--scheduler`` address before giving up."""
"""Frames per Dask task at least: ~9 pipelines x a few ms a frame dwarfs ~2 ms task overhead."""

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class EvalJob:
    """What every batch needs besides its frame records (picklable)."""

    pipelines: tuple[str, ...]
    prior_offset_m: float
    seed: int
    window_m: float
    source: FlightSource | None = None
    heading_sigma_deg: float = 0.0


def prior_for(record: FrameRecord, seed: int, offset_m: float) -> np.ndarray:
    """Ground truth of ``record`` plus a seeded offset uniform on the disk of radius ``offset_m``."""
    rng = np.random.default_rng([int(seed), int(record.index)])
    r = offset_m * math.sqrt(rng.random())
    a = 2.0 * math.pi * rng.random()
    e, n = record.position  # type: ignore[misc]
    return np.array([e + r * math.cos(a), n + r * math.sin(a)])


def run_batch(
    job: EvalJob, records: Sequence[FrameRecord], flight: Flight | None = None
) -> list[dict[str, Any]]:
    """Rows of every pipeline of ``job`` on the frames of ``records`` (one dict per row)."""
    if flight is None:
        flight, pipes = _worker_state(job)
    else:
        pipes = [Pipeline.from_spec(s) for s in job.pipelines]
    return _rows(job, flight.with_records(list(records)), pipes)


def _rows(job: EvalJob, frames: Flight, pipes: Sequence[Pipeline]) -> list[dict[str, Any]]:
    rows = []
    reference = frames.reference
    for frame in frames:
        prior = prior_for(frame.record, job.seed, job.prior_offset_m)
        truth = np.asarray(frame.position, dtype=float)
        for pipe in pipes:
            m = pipe.locate(
                frame,
                reference,
                prior,
                window_m=job.window_m,
                heading_sigma_deg=job.heading_sigma_deg,
            )
            err = float(np.hypot(*(m.position - truth))) if m.valid else math.nan
            innov = float(np.hypot(*(m.position - prior))) if m.valid else math.nan
            rows.append(
                {
                    "frame": frame.index,
                    "frame_name": frame.name,
                    "pipeline": pipe.name,
                    "label": frame.label or "",
                    "error_m": err,
                    "runtime_ms": float(m.runtime_ms),
                    "confidence": float(m.confidence),
                    "valid": bool(m.valid),
                    "reason": m.reason,
                    "cpu_ms": float(m.extras.get("cpu_ms", math.nan)),
                    "innovation_m": innov,
                }
            )
        if interrupt_signal() is not None:
            break  # SIGINT/SIGTERM (serial run): every row of this frame is in; stop here
    return rows


_local = threading.local()  # Dask may run tasks on threads of one process: one state each


def _worker_state(job: EvalJob) -> tuple[Flight, list[Pipeline]]:
    if job.source is None:
        raise ConfigError("a worker needs a flight source to re-open the flight")
    key = (job.source.key, job.pipelines)
    state = getattr(_local, "state", None)
    if state is None or state[0] != key:
        flight = job.source.open()
        if flight.reference is None:
            raise DataError(f"flight {flight.name}: no reference map to match against")
        state = (key, flight, [Pipeline.from_spec(s) for s in job.pipelines])
        _local.state = state
    return state[1], state[2]


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)  # one process per core already; OpenCV threads would oversubscribe
    # Ctrl-C reaches the whole process group: the parent decides, workers finish their batch.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _check_flight(flight: Flight, records: Sequence[FrameRecord]) -> None:
    if flight.reference is None:
        raise DataError(f"flight {flight.name}: no reference map to match against")
    for rec in records:
        who = f"flight {flight.name}, frame {rec.index} ({rec.name or 'unnamed'})"
        if rec.position is None or not all(math.isfinite(v) for v in rec.position):
            raise DataError(f"{who}: no ground-truth position; evaluation needs one per frame")
    # Priors are checked here too, so that a bad frame stops the run before any worker starts.
    for rec in records:
        frame_priors(rec)


def check_options(
    *,
    prior_offset_m: float = DEFAULT_PRIOR_OFFSET_M,
    window_m: float = DEFAULT_WINDOW_M,
    n_workers: int | None = None,
    batch_size: int | None = None,
    heading_sigma_deg: float = 0.0,
) -> None:
    """:class:`ConfigError` for an option of :func:`evaluate_flight` out of range."""
    if not (math.isfinite(prior_offset_m) and prior_offset_m >= 0):
        raise ConfigError(f"prior offset must be >= 0 metres, got {prior_offset_m!r}")
    if not (math.isfinite(heading_sigma_deg) and heading_sigma_deg >= 0):
        raise ConfigError(f"heading sigma must be >= 0 degrees, got {heading_sigma_deg!r}")
    if not (math.isfinite(window_m) and window_m > 0):
        raise ConfigError(f"search window must be > 0 metres, got {window_m!r}")
    if n_workers is not None and int(n_workers) < 1:
        raise ConfigError(f"workers must be >= 1, got {n_workers}")
    if batch_size is not None and int(batch_size) < 1:
        raise ConfigError(f"batch size must be >= 1, got {batch_size}")


def evaluate_flight(
    flight: Flight | FlightSource,
    pipelines: str | Sequence[str] = "paper",
    *,
    prior_offset_m: float = DEFAULT_PRIOR_OFFSET_M,
    seed: int = 0,
    window_m: float = DEFAULT_WINDOW_M,
    heading_sigma_deg: float = 0.0,
    frames: Sequence[int] | None = None,
    scheduler: Any = None,
    n_workers: int | None = None,
    batch_size: int | None = None,
    progress: Progress | None = None,
) -> PerformanceTable:
    """Run ``pipelines`` (specs or presets) on the frames of ``flight`` -> ``PerformanceTable``.

    ``flight`` is a :class:`Flight` or a flight source; ``frames`` selects frames by position
    (default all). ``scheduler`` is a Dask address (``tcp://HOST:PORT``) or a
    ``dask.distributed.Client``; otherwise ``n_workers`` local processes (None: one per core,
    1: in this process). ``progress(done, total)`` is called as frames complete.

    ``heading_sigma_deg``: the stated 1-sigma error of the frames' heading priors; each fix
    then searches the headings within +-3 sigma (``locate``'s search). 0 (the default) uses
    the prior as exact: one match per fix, the paper's pipelines as the paper ran them. On
    NAIP renders whose priors are 3 deg off (std), a prior 3-7 deg off was what failed the
    fixes that failed (dev seeds 3-4 at 600 m: 72-77 % within 15 m, 97-100 % searched).
    """
    specs = tuple(expand_pipelines(pipelines))
    check_options(
        prior_offset_m=prior_offset_m,
        window_m=window_m,
        n_workers=n_workers,
        batch_size=batch_size,
        heading_sigma_deg=heading_sigma_deg,
    )
    source = flight if isinstance(flight, FlightSource) else source_of(flight)
    fl = flight.open() if isinstance(flight, FlightSource) else flight
    records = fl.records if frames is None else [fl.records[int(i)] for i in frames]
    _check_flight(fl, records)
    job = EvalJob(
        specs, float(prior_offset_m), int(seed), float(window_m), source, float(heading_sigma_deg)
    )
    total = len(records)
    if total == 0:
        return PerformanceTable.empty()
    workers = _n_workers(n_workers, scheduler)
    if scheduler is None and workers > 1 and source is None:
        warnings.warn(
            f"flight {fl.name} has no flight source for worker processes; running serially",
            stacklevel=2,
        )
        workers = 1
    size = _batch_size(batch_size, total, workers, dask=scheduler is not None)
    batches = [records[i : i + size] for i in range(0, total, size)]
    if scheduler is not None:
        rows = _run_dask(scheduler, job, batches, progress, total)
    elif workers == 1:
        pipes = [Pipeline.from_spec(s) for s in specs]
        rows, done = [], 0
        for batch in batches:
            rows.extend(_rows(job, fl.with_records(batch), pipes))
            done += len(batch)
            if progress:
                progress(done, total)
            if interrupt_signal() is not None:
                break
    else:
        rows = _run_processes(job, batches, workers, progress, total)
    return PerformanceTable.from_rows(rows).sorted() if rows else PerformanceTable.empty()


def _n_workers(n_workers: int | None, scheduler: Any) -> int:
    if n_workers is None:
        return 1 if scheduler is not None else max(1, os.cpu_count() or 1)
    if int(n_workers) < 1:
        raise ConfigError(f"workers must be >= 1, got {n_workers}")
    return int(n_workers)


def _batch_size(batch_size: int | None, total: int, workers: int, *, dask: bool) -> int:
    if batch_size is not None:
        if int(batch_size) < 1:
            raise ConfigError(f"batch size must be >= 1, got {batch_size}")
        return int(batch_size)
    # About four batches per worker balances load; Dask batches stay large against its overhead.
    size = max(1, math.ceil(total / (4 * workers)))
    return max(size, DASK_MIN_BATCH) if dask else size


def _run_processes(job, batches, workers, progress, total) -> list[dict[str, Any]]:
    # spawn, not fork: OpenCV's and Dask's threads do not survive a fork reliably.
    ctx = multiprocessing.get_context("spawn")
    rows: list[dict[str, Any]] = []
    done = 0
    with ProcessPoolExecutor(
        max_workers=min(workers, len(batches)), mp_context=ctx, initializer=_init_worker
    ) as pool:
        futures = {pool.submit(run_batch, job, b): len(b) for b in batches}
        for fut in as_completed(futures):
            rows.extend(fut.result())
            done += futures[fut]
            if progress:
                progress(done, total)
            if interrupt_signal() is not None:
                # Batches not started are dropped; running ones finish (workers ignore SIGINT).
                pool.shutdown(wait=True, cancel_futures=True)
                break
    return rows


def _run_dask(scheduler, job, batches, progress, total) -> list[dict[str, Any]]:
    if job.source is None:
        raise ConfigError(
            "running on a Dask cluster needs a flight source (a flight folder or synthetic seed) "
            "that workers can re-open"
        )
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError as exc:
        raise ConfigError(
            "--scheduler needs dask.distributed: pip install 'mlauvv[cluster]'"
        ) from exc
    own = not isinstance(scheduler, Client)
    if own:
        probe_dask(str(scheduler), DASK_CONNECT_TIMEOUT_S)
    try:
        client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT_S) if own else scheduler
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from exc
    except ValueError as exc:  # a malformed address: no port, unknown protocol
        raise ConfigError(
            f"bad Dask scheduler address {scheduler!r} (want tcp://HOST:PORT): {exc}"
        ) from exc
    try:
        futures = client.map(run_batch, [job] * len(batches), batches, pure=False)
        sizes = {f.key: len(b) for f, b in zip(futures, batches, strict=True)}
        rows: list[dict[str, Any]] = []
        done = 0
        for fut in dask_completed(futures):
            rows.extend(fut.result())
            done += sizes[fut.key]
            if progress:
                progress(done, total)
            if interrupt_signal() is not None:
                client.cancel(futures)
                break
        return rows
    finally:
        if own:
            client.close()


DASK_MAX_HANDSHAKE = 2**20
"""A Dask handshake is a few hundred bytes; a longer length prefix is not Dask speaking."""


def probe_dask(address: str, timeout: float) -> None:
    """Refuse ``tcp://HOST:PORT`` unless a Dask handshake arrives within ``timeout`` seconds.

    A Dask server sends its handshake as soon as it accepts (an 8-byte length, then that many
    bytes). ``distributed`` itself would allocate whatever length a foreign server's first
    bytes spell (exabytes) or wait forever on a listener that never writes.
    """
    import socket
    import struct
    from urllib.parse import urlsplit

    if not address.startswith("tcp://"):
        return  # other protocols (tls, inproc, ucx): Dask's own checks
    try:
        parts = urlsplit(address)
        host, port = parts.hostname, parts.port
    except ValueError:
        return  # malformed: Client says how
    if not host or port is None:
        return
    deadline = time.monotonic() + timeout

    def recv_exactly(sock: socket.socket, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            sock.settimeout(left)
            chunk = sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionResetError("closed by the server")
            buf += chunk
        return buf

    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            (n,) = struct.unpack("<Q", recv_exactly(sock, 8))
            if not 0 < n <= DASK_MAX_HANDSHAKE:
                raise ConfigError(
                    f"--scheduler {address}: the server there does not speak Dask's protocol "
                    f"(its first bytes announce a {n}-byte message)"
                )
            recv_exactly(sock, n)
    except TimeoutError:
        raise ConfigError(
            f"--scheduler {address}: no Dask handshake within {timeout:g} s (is it a Dask "
            "scheduler?)"
        ) from None
    except OSError as exc:
        raise ConfigError(f"cannot reach the Dask scheduler {address!r}: {exc}") from exc

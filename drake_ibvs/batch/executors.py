"""Where the runs of a comparison go: this process, local worker processes, or Dask.

Every executor takes the work, a list of (spec, scenario), and calls ``on_row`` in this process
with each run's row as soon as the run finishes (in the order they finish), so the caller can
record it at once.

* :func:`run_here`: one run after the other in this process.
* :func:`run_in_processes`: ``jobs`` worker processes (``spawn``), each fed one run at a time
  over its own pipe. The parent waits on the pipes and the processes together, so a worker
  that dies (``kill -9``, a segfault, the OOM killer) is seen at once: its run is recorded as
  ``error: worker died`` and a fresh worker takes the rest. Knowing which run each worker holds
  is why this is not ``concurrent.futures.ProcessPoolExecutor``, whose broken pool fails every
  run in flight and cannot say whose worker died.
* :func:`run_on_dask`: a Dask distributed cluster, at an address or a ``LocalCluster`` on
  loopback. A run whose worker dies ends as ``KilledWorker``, recorded as ``worker died``.

Workers ignore SIGINT: Ctrl-C reaches the parent, which stops submitting, stops its workers
and lets ``KeyboardInterrupt`` through to the caller. Local workers also die with the parent
(Linux ``PR_SET_PDEATHSIG``), so a parent killed with ``kill -9`` leaves no process behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from drake_ibvs.batch.specs import RunSpec, failed_row, run_one
from drake_ibvs.diagram.scenario import Scenario
from drake_ibvs.errors import DrakeIbvsError

__all__ = ["WORKER_DIED", "run_here", "run_in_processes", "run_on_dask"]

Work = Sequence[tuple[RunSpec, Scenario]]
OnRow = Callable[[dict[str, Any]], None]
#: The error of a run whose worker process died under it.
WORKER_DIED = "worker died"
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_PR_SET_PDEATHSIG = 1


def run_here(work: Work, on_row: OnRow) -> None:
    """Each run in this process, in order."""
    for spec, scenario in work:
        on_row(run_one(spec, scenario))


@contextlib.contextmanager
def _children_ignore_sigint() -> Iterator[None]:
    """Processes started in here inherit an ignored SIGINT (it survives ``exec``)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread handles signals; the workers ignore SIGINT themselves
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _one_thread_each() -> None:
    """One BLAS thread per worker: the workers share the cores (inherited at spawn)."""
    for variable in _THREAD_VARIABLES:
        os.environ.setdefault(variable, "1")


def _die_with_parent(parent: int) -> None:
    """Ask Linux to SIGKILL this process when its parent dies (elsewhere: nothing)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before we asked
        os._exit(1)


def _worker_main(connection: multiprocessing.connection.Connection, parent: int) -> None:
    """A worker's loop: receive (spec, scenario), send back the row; None or EOF ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    while True:
        try:
            item = connection.recv()
        except EOFError:
            return
        if item is None:
            return
        connection.send(run_one(*item))


class _Worker:
    """One worker process, its pipe and the run it holds."""

    def __init__(self, context: multiprocessing.context.BaseContext) -> None:
        self.connection, child_end = context.Pipe()
        self.process = context.Process(
            target=_worker_main, args=(child_end, os.getpid()), daemon=True
        )
        with _children_ignore_sigint():
            self.process.start()
        child_end.close()
        self.spec: RunSpec | None = None

    def give(self, spec: RunSpec, scenario: Scenario) -> bool:
        """Send a run; False if the worker is gone."""
        try:
            self.connection.send((spec, scenario))
        except OSError:
            return False
        self.spec = spec
        return True

    def take(self) -> dict[str, Any] | None:
        """The finished run's row, or None if the worker died (call when it is ready)."""
        try:
            if self.connection.poll():
                return self.connection.recv()
        except Exception:  # noqa: BLE001 - a torn message from a dying worker: it died
            pass
        return None

    def death(self) -> str:
        """How the process ended, e.g. ``"killed by SIGKILL"``."""
        self.process.join(timeout=5.0)
        code = self.process.exitcode
        if code is not None and code < 0:
            with contextlib.suppress(ValueError):
                return f"killed by {signal.Signals(-code).name}"
        return f"exit code {code}"

    def stop(self) -> None:
        """End the process (at once: a held run is abandoned) and close the pipe."""
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=5.0)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
        self.connection.close()


def run_in_processes(work: Work, on_row: OnRow, jobs: int) -> None:
    """The runs on ``jobs`` worker processes (module docstring)."""
    _one_thread_each()
    context = multiprocessing.get_context("spawn")
    pending = deque(work)
    workers: list[_Worker] = []

    def feed(worker: _Worker) -> _Worker:
        while pending:
            spec, scenario = pending[0]
            if worker.give(spec, scenario):
                pending.popleft()
                return worker
            worker.stop()  # it died while idle: no run lost, start another
            worker = _Worker(context)
        return worker

    try:
        for _ in range(min(jobs, len(pending))):
            workers.append(_Worker(context))
        workers = [feed(worker) for worker in workers]
        while busy := [worker for worker in workers if worker.spec is not None]:
            handles = {worker.connection: worker for worker in busy}
            handles |= {worker.process.sentinel: worker for worker in busy}
            ready = {handles[h] for h in multiprocessing.connection.wait(list(handles))}
            for worker in ready:
                spec, worker.spec = worker.spec, None
                row = worker.take()
                if row is None:
                    row = failed_row(spec, WORKER_DIED, worker_exit=worker.death())
                    worker.stop()
                    workers.remove(worker)
                    if pending:  # a fresh worker for the rest
                        workers.append(worker := _Worker(context))
                on_row(row)
                if worker in workers:
                    workers[workers.index(worker)] = feed(worker)
    finally:
        for worker in workers:
            worker.stop()


def run_on_dask(work: Work, on_row: OnRow, scheduler: str, jobs: int) -> None:
    """The runs on a Dask cluster: ``scheduler`` is its address, or ``"local"`` for a
    ``LocalCluster`` of ``jobs`` single-threaded worker processes on 127.0.0.1.

    Raises:
        DrakeIbvsError: Dask distributed is not installed, or the scheduler cannot be reached.
    """
    try:
        import dask
        import distributed
    except ImportError:
        raise DrakeIbvsError(
            "--scheduler needs Dask distributed: pip install 'drake-ibvs[cluster]'."
        ) from None
    with contextlib.ExitStack() as stack:
        if scheduler == "local":
            # One death is one failed run: no retry, and one run per worker at a time (so a
            # dead worker takes no queued run down with it). No statistical profiler: its
            # stack sampling every 10 ms slows these Python-heavy runs by about a third.
            stack.enter_context(
                dask.config.set(
                    {
                        "distributed.scheduler.allowed-failures": 0,
                        "distributed.scheduler.worker-saturation": 1.0,
                        "distributed.worker.profile.enabled": False,
                    }
                )
            )
            _one_thread_each()
            with _children_ignore_sigint():
                cluster = stack.enter_context(
                    distributed.LocalCluster(
                        n_workers=jobs,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=None,
                        # A run's own failure comes back in its row; what the workers log
                        # at ERROR (a missed heartbeat while Ctrl-C stops the scheduler on a
                        # loaded machine, with its traceback) is no news to the user.
                        silence_logs=logging.CRITICAL,
                    )
                )
            client = stack.enter_context(distributed.Client(cluster))
        else:
            try:  # waits up to distributed.comm.timeouts.connect (Dask's config; 30 s)
                client = stack.enter_context(distributed.Client(scheduler))
            except (OSError, TimeoutError, ValueError) as error:
                raise DrakeIbvsError(
                    f"cannot reach the Dask scheduler at {scheduler!r}: {error}"
                ) from error
        window = max(1, sum(client.nthreads().values()))
        _submit_and_collect(client, distributed, work, on_row, window)


def _submit_and_collect(client, distributed, work: Work, on_row: OnRow, window: int) -> None:
    """Keep ``window`` runs in flight, record each as it finishes; cancel the rest on exit."""
    pending = deque(work)
    spec_of = {}
    finished = distributed.as_completed()

    def submit() -> None:
        spec, scenario = pending.popleft()
        future = client.submit(run_one, spec, scenario, pure=False, retries=0)
        spec_of[future] = spec
        finished.add(future)

    try:
        for _ in range(min(window, len(pending))):
            submit()
        for future in finished:
            spec = spec_of.pop(future)
            try:
                row = future.result()
            except distributed.KilledWorker:
                row = failed_row(spec, WORKER_DIED, worker_exit="KilledWorker")
            except Exception as error:  # noqa: BLE001 - the cluster's failure is the run's
                row = failed_row(spec, repr(error))
            on_row(row)
            if pending:
                submit()
    finally:
        if spec_of:
            client.cancel(list(spec_of))

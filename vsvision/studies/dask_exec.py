"""The ``dask`` executor of a study: every run sent to an existing ``dask.distributed``
scheduler, with every wait bounded.

A malformed address is refused before any connection (exit 2); an address where no scheduler
answers within ``timeout_s`` (a port that accepts connections but speaks no dask, a host that
does not answer) is one line (exit 2); a cluster left without workers for ``timeout_s``, a run
that kills its workers (``KilledWorker``) or a scheduler lost mid-study end the study with one
line (exit 1, :class:`ExecutorError`), the finished rows kept: a rerun resumes. While no run
finishes, a waiting line says how many workers the scheduler has.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterable

from ..errors import ConfigError, VsvisionError

#: Addresses dask.distributed understands: a scheme it speaks, or host:port (tcp).
_ADDRESS = re.compile(r"^((tcp|tls|ucx|inproc)://)?[^\s/:]+(:\d{1,5})?$|^inproc://\S+$")


class ExecutorError(VsvisionError):
    """The executor lost its workers or its scheduler; the finished rows are kept (exit 1)."""

    exit_code = 1


def check_address(address: str) -> None:
    """Refuse an address that is no dask scheduler address (one line, exit 2)."""
    if not address or not _ADDRESS.match(address.strip()):
        raise ConfigError(f"--dask {address!r}: not a scheduler address (tcp://HOST:PORT, "
                          f"tls://HOST:PORT or HOST:PORT)")


def connect(address: str, timeout_s: float):
    """A ``distributed.Client`` of the scheduler at ``address``, or a one-line
    :class:`ConfigError` if none answers within ``timeout_s`` (the attempt runs in a daemon
    thread: a peer that accepts the connection and never answers cannot hang the study)."""
    check_address(address)
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--dask needs dask.distributed: pip install 'vsvision[dask]'") \
            from None
    box: dict = {}

    def attempt() -> None:
        try:
            box["client"] = Client(address, timeout=timeout_s, set_as_default=False)
        except BaseException as exc:           # reported below, in the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=attempt, daemon=True, name="vsvision-dask-connect")
    worker.start()
    worker.join(timeout_s + 2.0)
    if "client" in box:
        return box["client"]
    why = box.get("error")
    detail = f" ({type(why).__name__}: {why})" if why is not None else ""
    raise ConfigError(f"--dask {address}: no dask scheduler answered within {timeout_s:g} s"
                      f"{detail}")


def _lost(address: str, exc: BaseException) -> ExecutorError:
    return ExecutorError(f"--dask {address}: lost the scheduler ({exc}); the finished rows are "
                         f"kept, a rerun resumes")


def iter_dask(run_one: Callable, specs: list, address: str, timeout_s: float = 30.0,
              say: Callable[[str], None] | None = None) -> Iterable[dict]:
    """Yield the rows of ``specs`` run by ``run_one`` on the scheduler at ``address``, as they
    finish (see the module docstring for every way this ends)."""
    client = connect(address, timeout_s)
    try:
        futures = client.map(run_one, specs, key=[f"vsvision-{s.id}" for s in specs],
                             pure=False)
        pending = list(futures)
        quiet_since = time.monotonic()
        no_workers_since: float | None = None
        while pending:
            done = [f for f in pending if f.done()]
            pending = [f for f in pending if not f.done()]
            if not done:
                time.sleep(0.2)
            for f in done:
                if f.status not in ("finished", "error"):     # cancelled, or lost with its
                    # worker or with the scheduler: a client that stops running within a
                    # second has lost its scheduler (a failure path: the wait is bounded)
                    t_end = time.monotonic() + 1.0
                    while client.status == "running" and time.monotonic() < t_end:
                        time.sleep(0.1)
                    if client.status != "running":
                        raise _lost(address, f"run '{f.key}' {f.status}, client "
                                             f"{client.status}")
                    raise ExecutorError(
                        f"--dask {address}: run '{f.key}' was {f.status} (its worker gone?); "
                        f"the finished rows are kept, a rerun resumes")
                try:
                    yield f.result(timeout=timeout_s)
                except TimeoutError:
                    raise ExecutorError(f"--dask {address}: run '{f.key}' gave no result within "
                                        f"{timeout_s:g} s (--dask-timeout; its worker gone?); "
                                        f"the finished rows are kept, a rerun resumes") from None
                except OSError as exc:
                    raise _lost(address, exc) from None
                except Exception as exc:
                    if type(exc).__name__ in ("KilledWorker", "CancelledError",
                                              "FutureCancelledError"):
                        raise ExecutorError(
                            f"--dask {address}: a run killed its workers or was cancelled "
                            f"({type(exc).__name__}: {exc}); the finished rows are kept, a "
                            f"rerun resumes") from None
                    raise
            now = time.monotonic()
            if done:
                quiet_since, no_workers_since = now, None
                continue
            try:
                n_workers = len(client.scheduler_info().get("workers", {}))
            except Exception as exc:
                raise _lost(address, exc) from None
            if n_workers == 0:
                no_workers_since = no_workers_since or now
                if now - no_workers_since > timeout_s:
                    raise ExecutorError(f"--dask {address}: the scheduler has had no worker "
                                        f"for {timeout_s:g} s (--dask-timeout); "
                                        f"{len(pending)} runs not done, the finished rows are "
                                        f"kept, a rerun resumes")
            else:
                no_workers_since = None
            if say is not None and now - quiet_since > 10.0:
                say(f"waiting for {len(pending)} runs on {n_workers} dask worker(s)")
                quiet_since = now
    finally:
        try:
            client.close(timeout=5)
        except Exception:
            pass


__all__ = ["ExecutorError", "check_address", "connect", "iter_dask"]

"""Child processes of the package (the figure worker, the render helper): how to stop one."""

from __future__ import annotations


def stop_child(proc, conn, timeout_s: float = 2.0) -> None:
    """Stop a child process that serves requests on ``conn`` until it receives ``None``: send
    it, wait ``timeout_s``, terminate it if it is still alive, close the connection."""
    try:
        if proc.is_alive():
            try:
                conn.send(None)
            except (OSError, BrokenPipeError):
                pass
            proc.join(timeout=timeout_s)
        if proc.is_alive():
            proc.terminate()
    finally:
        conn.close()


__all__ = ["stop_child"]

"""Writing output files so that a failed write never leaves a truncated file behind."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from quadctl.errors import ConfigError

__all__ = ["write_text_atomic", "write_bytes_atomic"]


def write_text_atomic(path: str | Path, text: str, where: str | None = None) -> Path:
    """Write ``text`` (as UTF-8, newlines as given) to ``path`` atomically: see :func:`write_bytes_atomic`."""
    return write_bytes_atomic(path, text.encode("utf-8"), where)


def write_bytes_atomic(path: str | Path, data: bytes, where: str | None = None) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, renamed over it at the end.

    Parameters
    ----------
    path : str or Path
    data : bytes
    where : str, optional
        The option or field the path came from, for the error (the path itself by default).

    Raises
    ------
    ConfigError
        When the folder cannot take the file (full disk, read-only, a size limit): the old file, if
        any, is unchanged and no temporary file is left.
    """
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if p.exists():
            # Keep the target's permissions: the temporary file is created private (0600).
            os.chmod(tmp, p.stat().st_mode & 0o7777)
        else:
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
        tmp = None
    except OSError as exc:
        raise ConfigError(
            where or str(p), f"could not be written ({exc.strerror or exc}); any old file there is unchanged", str(p)
        ) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

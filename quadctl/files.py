"""Output files: checked before any work (suffix, folder, not an input), written so that a failed write
never leaves a truncated file behind."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from quadctl.errors import ConfigError

__all__ = ["vehicle_files", "not_an_input", "output_file", "output_folder", "write_bytes_atomic", "write_text_atomic"]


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


def output_folder(path: str, option: str) -> Path:
    """A folder to write figures into, checked before any work: it may exist (as a folder) or be creatable.

    Raises
    ------
    ConfigError
        Naming ``option`` when the path is a file or cannot be created.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(option, "is an existing file, not a folder", path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(option, f"cannot create the folder ({exc.strerror})", path) from None
    return p


def output_file(path: str, option: str, suffixes: tuple[str, ...], inputs: tuple[str | Path | None, ...] = ()) -> Path:
    """A file to write, checked before any work: known suffix, a folder that exists and is writable, and
    none of the command's ``inputs`` (writing there would destroy what the command read)."""
    p = Path(path)
    not_an_input(p, option, inputs)
    if p.suffix.lower() not in suffixes:
        raise ConfigError(option, f"unsupported format '{p.suffix or '(none)'}'; use {', '.join(suffixes)}", path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise ConfigError(option, f"folder {folder} does not exist", path)
    if not os.access(folder, os.W_OK) or (p.exists() and (p.is_dir() or not os.access(p, os.W_OK))):
        raise ConfigError(option, "cannot be written", path)
    return p


def not_an_input(p: Path, option: str, inputs: tuple[str | Path | None, ...]) -> None:
    """Refuse an output path that is one of ``inputs`` (a ``ConfigError`` naming ``option`` and both)."""
    for source in inputs:
        if source is not None and Path(source).resolve() == p.resolve():
            raise ConfigError(
                option, f"is {source}, one of this command's inputs, which writing it would destroy", str(p)
            )


def vehicle_files(source: str | None) -> tuple[Path, ...]:
    """The file a ``--vehicle`` option reads: a YAML path (empty for a preset name or None)."""
    if source is None:
        return ()
    p = Path(source)
    return (p,) if p.suffix.lower() in (".yaml", ".yml") or p.exists() else ()

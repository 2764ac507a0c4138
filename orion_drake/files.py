"""Writing outputs safely: files whole (a temporary name, then a rename), so
that an interrupted run never leaves a half-written file; folders replaced
only when this project wrote them; outputs kept apart from inputs."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np


def write_atomically(path: Path, text: str) -> None:
    """Writes ``text`` (UTF-8) to ``path`` through a temporary file and a rename."""
    write_atomically_bytes(path, text.encode())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomically_bytes(path: Path, data: bytes) -> Path:
    """Writes ``data`` to ``path`` through a temporary file and a rename. The
    file gets the permissions of any new file (0666 less the umask: readable
    by others where the umask allows), not the temporary file's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Writes an RGB image as PNG through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    if not cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        tmp.unlink(missing_ok=True)
        raise OSError(f"cannot write {path}")
    tmp.replace(path)


def check_apart(out: Path, inputs: dict[str, Path | None], flag: str = "--out") -> None:
    """Refuses an output path that is, is inside, or contains one of the
    ``inputs`` (name for the error -> path; None entries are skipped)."""
    from orion_drake.errors import OrionError

    out_r = Path(out).expanduser().resolve()
    for name, path in inputs.items():
        if path is None:
            continue
        in_r = Path(path).expanduser().resolve()
        if out_r == in_r or in_r in out_r.parents or out_r in in_r.parents:
            how = ("is" if out_r == in_r else "is inside" if in_r in out_r.parents
                   else "contains")
            raise OrionError(f"{flag}: {out} {how} the {name} {path}; write the output elsewhere")


def check_not_under_a_file(path: Path, flag: str) -> None:
    """Refuses a path whose nearest existing ancestor is a regular file."""
    from orion_drake.errors import OrionError

    parent = next((p for p in Path(path).parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise OrionError(f"{flag}: {path}: {parent} is a file, not a folder")


def check_output_file(path: Path, flag: str, suffix: str | None = None) -> None:
    """Refuses an output file path that cannot be written: a folder, one
    under a regular file, or (``suffix``) one of another kind."""
    from orion_drake.errors import OrionError

    path = Path(path)
    if path.is_dir():
        raise OrionError(f"{flag}: {path} is a folder")
    check_not_under_a_file(path, flag)
    if suffix and path.suffix.lower() != suffix:
        raise OrionError(f"{flag}: {path} must end with {suffix}")


def check_replaceable(path: Path, is_ours: Callable[[Path], bool], what: str,
                      overwrite: bool, flag: str = "--out") -> None:
    """Before writing the folder ``path``: refuses an existing one unless
    ``overwrite``, and with ``overwrite`` one that ``is_ours`` does not
    recognise as a ``what`` this project wrote (so nothing else is replaced)."""
    from orion_drake.errors import OrionError

    path = Path(path)
    if not path.exists() and not path.is_symlink():
        check_not_under_a_file(path, flag)
        return
    if not overwrite:
        raise OrionError(f"{flag}: {path} already exists (pass --overwrite to replace it)")
    if not path.is_dir() or path.is_symlink() or not is_ours(path):
        raise OrionError(f"{flag}: {path} exists and is not a {what} written by orion_drake; "
                         "--overwrite replaces only those")


def replace_folder(staged: Path, dest: Path) -> Path:
    """Moves the finished folder ``staged`` to ``dest`` (same file system),
    replacing a folder there: the old one is renamed aside, the new one
    renamed in, the old one removed. Leftovers of a replacement interrupted
    earlier (``.NAME.old-PID`` of a process no longer running) go too."""
    staged, dest = Path(staged), Path(dest)
    _remove_stale_backups(dest)
    if not dest.exists():
        os.replace(staged, dest)
        return dest
    backup = dest.with_name(f".{dest.name}.old-{os.getpid()}")
    os.replace(dest, backup)
    try:
        os.replace(staged, dest)
    except BaseException:
        os.replace(backup, dest)
        raise
    shutil.rmtree(backup, ignore_errors=True)
    return dest


def _remove_stale_backups(dest: Path) -> None:
    for old in dest.parent.glob(f".{dest.name}.old-*"):
        pid = old.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(old, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

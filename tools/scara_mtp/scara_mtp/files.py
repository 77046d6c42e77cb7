"""Writing a set of files into a directory so that the set is replaced whole or not at all.

The new files are written (and fsync'ed) into a fresh sibling directory, which then takes the
target's place in one step: ``rename`` when the target does not exist, else an atomic swap of
the two directories (Linux ``renameat2(RENAME_EXCHANGE)``, through the extension). A crash or
a kill at any point leaves the target either as it was or with the complete new set; at most a
hidden ``.NAME.*.tmp`` sibling is left behind, which the next write does not reuse.

With ``keep_others`` (what ``Plan.save`` does), entries of the old directory that are not in
the set are carried into the new one before the swap (files as hard links, symbolic links
copied); sub-directories are moved in right after it, so for that instant they are missing
from the target. Where the file system cannot swap (EINVAL), the old directory is renamed
aside first and the new one renamed in: the one case with an instant in which the target is
missing (ext4, xfs, btrfs and tmpfs swap).

Special files are written into, never renamed over: a set member whose current entry is a
FIFO, a device (``/dev/null``) or a symbolic link to one stays in place and receives the bytes
after the swap.
"""

from __future__ import annotations

import errno
import os
import secrets
import shutil
import stat
from collections.abc import Mapping
from pathlib import Path

from ._native import lib


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on a directory; the content is complete
        pass
    finally:
        os.close(fd)


def _write_new(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # mode as open() gives it
    try:
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
        os.fsync(fd)
    finally:
        os.close(fd)


def _is_special(path: Path) -> bool:
    """An existing entry that is not a regular file or directory (following symbolic links)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def _staging_dir(parent: Path, name: str) -> Path:
    while True:
        p = parent / f".{name}.{secrets.token_hex(6)}.tmp"
        try:
            os.mkdir(p, 0o777)  # the umask applies, as for any new directory
            return p
        except FileExistsError:
            continue


def _exchange(a: Path, b: Path) -> bool:
    """Swap a and b atomically; False where the file system cannot."""
    err = lib.scara_py_exchange(os.fsencode(a), os.fsencode(b))
    if err == 0:
        return True
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def write_file_set(target: str | os.PathLike[str], files: Mapping[str, bytes], *,
                   keep_others: bool) -> Path:
    """Make directory ``target`` hold ``files`` (name -> bytes; plain names, no slashes).

    keep_others: keep the entries of an existing target that are not in ``files``; otherwise
    the target afterwards holds exactly ``files``. Creates missing parent directories.
    Returns the target path. Raises OSError (NotADirectoryError when target is not a
    directory), with nothing changed.
    """
    for name in files:
        if not name or "/" in name or name in (".", ".."):
            raise ValueError(f"not a plain file name: {name!r}")
    target = Path(target)
    if target.is_symlink() and target.is_dir():
        target = target.resolve()  # replace the directory the link points to, keep the link
    target = Path(os.path.abspath(target))
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "not a directory", str(target))
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = _staging_dir(parent, target.name)
    try:
        special = {n: d for n, d in files.items() if _is_special(target / n)}
        for name, data in files.items():
            if name not in special:
                _write_new(staging / name, data)
        later: list[str] = []
        existed = target.is_dir()
        if existed:
            os.chmod(staging, stat.S_IMODE(os.stat(target).st_mode))
            for entry in os.scandir(target):
                if entry.name in files and entry.name not in special:
                    continue
                if not keep_others and entry.name not in special:
                    continue
                if entry.is_dir(follow_symlinks=False):
                    later.append(entry.name)
                elif entry.is_symlink():
                    os.symlink(os.readlink(entry.path), staging / entry.name)
                else:
                    os.link(entry.path, staging / entry.name, follow_symlinks=False)
        _fsync_dir(staging)
        if not existed:
            try:
                os.rename(staging, target)
            except OSError as err:  # created meanwhile by someone else
                if err.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                    raise
                return write_file_set(target, files, keep_others=keep_others)
            staging = None  # type: ignore[assignment]
        elif not _exchange(staging, target):
            aside = _staging_dir(parent, target.name + ".old")
            os.rmdir(aside)
            os.rename(target, aside)
            os.rename(staging, target)
            staging = aside
        _fsync_dir(parent)
        if staging is not None:
            for name in later:  # staging now holds the old directory
                os.rename(staging / name, target / name)
        for name, data in special.items():
            with open(target / name, "wb") as f:
                f.write(data)
        return target
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)

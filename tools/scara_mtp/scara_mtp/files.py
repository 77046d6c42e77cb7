"""Writing a set of files into a directory so that the set is replaced whole or not at all.

The new files are written (and fsync'ed) into a fresh sibling directory, which then takes the
target's place in one step: ``rename`` when the target does not exist, else an atomic swap of
the two directories (Linux ``renameat2(RENAME_EXCHANGE)``, through the extension). A crash or
a kill at any point leaves the target either as it was or with the complete new set; at most a
hidden ``.NAME.*.tmp`` sibling is left behind, which the next write does not reuse. A file
that replaces an old one keeps the old one's mode; new files get 0666 & ~umask.

With ``keep_others`` (what ``Plan.save`` does), entries of the old directory that are not in
the set are carried into the new one before the swap (files as hard links, symbolic links
copied); sub-directories are moved in right after it, so for that instant they are missing
from the target. Where the file system cannot swap (EINVAL), the old directory is renamed
aside first and the new one renamed in: the one case with an instant in which the target is
missing (ext4, xfs, btrfs and tmpfs swap).

Members that are not plain files follow the CLI layer's rules (tools/cli/cli.h): a special
file (a FIFO, a device such as ``/dev/null``, or a link to one) is written into, never renamed
over; a symbolic link is written through (the file it finally points to is replaced, by a
temporary renamed over it, and the link stays a link); a directory in a member's place is an
error. Those targets are written once the new set is complete and before the swap, so they are
not part of the one-step replacement.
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


def _classify(path: Path) -> tuple[str, Path]:
    """("new" | "file" | "special" | "link", the path to write)."""
    if path.is_symlink():
        final = Path(os.path.realpath(path))
        if final.is_dir():
            raise IsADirectoryError(errno.EISDIR, "is a directory", str(path))
        return ("special" if _is_special(final) else "link"), final
    if not path.exists():
        return "new", path
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory", str(path))
    return ("special" if _is_special(path) else "file"), path


def _replace_through(final: Path, data: bytes) -> None:
    """Replace the file a link points to: a temporary beside it, renamed over it."""
    tmp = final.with_name(f".{final.name}.{secrets.token_hex(6)}.tmp")
    try:
        _write_new(tmp, data)
        if final.exists():
            os.chmod(tmp, stat.S_IMODE(os.stat(final).st_mode))
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_file_set(target: str | os.PathLike[str], files: Mapping[str, bytes], *,
                   keep_others: bool) -> Path:
    """Make directory ``target`` hold ``files`` (name -> bytes; plain names, no slashes).

    keep_others: keep the entries of an existing target that are not in ``files``; otherwise
    the target afterwards holds exactly ``files`` (and the links and special files among
    them). Creates missing parent directories. Returns the target path. Raises OSError
    (NotADirectoryError when target is not a directory, IsADirectoryError when a member is),
    with nothing changed.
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
    kinds = {n: _classify(target / n) for n in files}
    outside = {n for n, (k, _) in kinds.items() if k in ("special", "link")}
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = _staging_dir(parent, target.name)
    try:
        for name, data in files.items():
            kind, path = kinds[name]
            if kind in ("new", "file"):
                _write_new(staging / name, data)
                if kind == "file":
                    os.chmod(staging / name, stat.S_IMODE(os.stat(path).st_mode))
        later: list[str] = []
        existed = target.is_dir()
        if existed:
            os.chmod(staging, stat.S_IMODE(os.stat(target).st_mode))
            for entry in os.scandir(target):
                if entry.name in files and entry.name not in outside:
                    continue
                if not keep_others and entry.name not in outside:
                    continue
                if entry.is_dir(follow_symlinks=False):
                    later.append(entry.name)
                elif entry.is_symlink():
                    os.symlink(os.readlink(entry.path), staging / entry.name)
                else:
                    os.link(entry.path, staging / entry.name, follow_symlinks=False)
        _fsync_dir(staging)
        for name in sorted(outside):
            kind, path = kinds[name]
            if kind == "special":
                with open(path, "wb") as f:
                    f.write(files[name])
            else:
                _replace_through(path, files[name])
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
        return target
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)

"""Output files replaced whole or not at all, as the C programs do (tools/cli/cli.h, "Outputs").

    write_file(path, data)                 one file (bytes or str, str as UTF-8)
    write_set([(path, data), ...])         several files as one set: all new, or all as they were

Rules (the project's, shared with cli_write_set):
- a regular target gets its content in a temporary ".NAME.tmp.XXXXXX" beside it, written in
  full and fsync'ed, with the old file's mode (a new file: 0666 & ~umask), then renamed over
  it; a failure leaves the old file and no temporary;
- a target that exists and is not a regular file (/dev/null, /dev/full, a FIFO, a character
  device, a socket) is written into, never renamed over or removed; an error writing it is
  raised. In a set, such targets are written after every temporary is complete and before any
  rename, so a failure there still leaves the set's regular files untouched;
- a symbolic link is written through: the file it finally points to is the target, replaced
  as above, and the link stays a link (a dangling link creates the file it names);
- a directory as target, or the same file twice in a set, is an error (IsADirectoryError,
  ValueError); missing parent folders are created (and removed again if the set fails);
- in a set, each existing regular target is kept as a backup (a hard link, or the file itself
  renamed where the file system has no hard links) while the temporaries are renamed in; if a rename fails, the targets already swapped get their old content back
  (or are removed if they did not exist), then the error is raised.

Standard library only (reference_py uses numpy and nothing of the project's C or tools).
"""
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["write_file", "write_set"]


def _as_bytes(data):
    return data.encode("utf-8") if isinstance(data, str) else bytes(data)


def _target(path):
    """(the file to write: links followed, whether it exists and is special, its stat or None)."""
    real = Path(os.path.realpath(path))
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return real, False, None
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(f"{path}: is a directory")
    return real, not stat.S_ISREG(st.st_mode), st


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _make_parents(folder, made):
    """mkdir -p folder, appending the folders this call created (outermost first) to made."""
    missing = []
    p = folder
    while not p.exists():
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        os.mkdir(p)
        made.append(p)


def _write_fd(fd, data):
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _write_special(path, data):
    # O_TRUNC is ignored by FIFOs and devices; no O_CREAT: it exists (a vanished one is an error)
    fd = os.open(path, os.O_WRONLY | os.O_TRUNC)
    try:
        _write_fd(fd, data)
    finally:
        os.close(fd)


def _stage(real, st, data):
    """A complete, fsync'ed temporary beside real with the mode real has (or would get)."""
    fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.tmp.")
    try:
        _write_fd(fd, data)
        os.fsync(fd)
        os.fchmod(fd, stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask())
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    os.close(fd)
    return tmp


def write_file(path, data):
    """Replace one file whole or not at all (module docstring)."""
    write_set([(path, data)])


def write_set(items):
    """Replace the files of items [(path, data), ...] as one set (module docstring)."""
    items = [(Path(p), _as_bytes(d)) for p, d in items]
    if not items:
        return
    slots, seen, made = [], set(), []
    try:
        for given, data in items:
            if str(given) in ("", "-"):
                raise ValueError(f"{str(given)!r} is not a file name")
            real, special, st = _target(given)
            if real in seen:
                raise ValueError(f"{given}: the same file is in the set twice")
            seen.add(real)
            if not special:
                _make_parents(real.parent, made)
            slots.append({"given": given, "real": real, "special": special, "st": st, "data": data,
                          "tmp": None, "bak": None, "bak_renamed": False, "swapped": False})
        for s in slots:
            if not s["special"]:
                s["tmp"] = _stage(s["real"], s["st"], s["data"])
        for s in slots:
            if s["special"]:
                _write_special(s["real"], s["data"])
        for s in slots:
            if s["special"]:
                continue
            if s["st"] is not None and len(slots) > 1:
                bak = s["tmp"] + ".bak"
                try:
                    os.link(s["real"], bak)
                except OSError:  # no hard links here: the old file itself becomes the backup
                    os.rename(s["real"], bak)
                    s["bak_renamed"] = True
                s["bak"] = bak
            os.replace(s["tmp"], s["real"])
            s["tmp"], s["swapped"] = None, True
    except BaseException:
        for s in slots:  # put back what was swapped, remove what was made
            try:
                if s["swapped"] or s["bak_renamed"]:
                    if s["bak"]:
                        os.replace(s["bak"], s["real"])
                        s["bak"] = None
                    else:
                        os.unlink(s["real"])
                for k in ("tmp", "bak"):
                    if s[k]:
                        os.unlink(s[k])
            except OSError:
                pass
        for p in reversed(made):
            try:
                os.rmdir(p)
            except OSError:
                pass
        raise
    for s in slots:
        if s["bak"]:
            os.unlink(s["bak"])

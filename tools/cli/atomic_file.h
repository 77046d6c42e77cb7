/* atomic_file.h: replace a file all at once (host tools only: POSIX, heap, errno).
 *
 * Not a program: tools/cli/scara_*.c files become programs; this helper is linked into them.
 */
#ifndef ATOMIC_FILE_H
#define ATOMIC_FILE_H

#include <stddef.h>

/* Write len bytes of data to path so that path afterwards holds either its old content (or
 * does not exist, as before) or the complete new content, never a part of it.
 *
 * The bytes go to a temporary path.tmp.XXXXXX in the same directory (mkstemp), which is
 * written in full, fsync'ed, given mode 0666 & ~umask (what fopen would give) and renamed
 * over path; the directory is then fsync'ed (best effort). On any failure the temporary is
 * unlinked; only a crash or kill between mkstemp and rename can leave one behind. If path is
 * a symbolic link, the link itself is replaced. Reads the umask by setting it, so it is not
 * for use while other threads create files.
 *
 * data may be NULL only when len is 0. Returns 0 on success; -1 on failure, with a one-line
 * "path: what failed: system reason" in err (when err is not NULL and errlen > 0). */
int atomic_write_file(const char *path, const void *data, size_t len, char *err, size_t errlen);

#endif /* ATOMIC_FILE_H */

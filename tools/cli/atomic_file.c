#define _POSIX_C_SOURCE 200809L

#include "atomic_file.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define TMP_SUFFIX ".tmp.XXXXXX"

static void set_err(char *err, size_t errlen, const char *fmt, ...)
{
    if (err == NULL || errlen == 0)
    {
        return;
    }
    va_list ap;
    va_start(ap, fmt);
    (void)vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

static int write_all(int fd, const unsigned char *p, size_t len)
{
    while (len > 0)
    {
        ssize_t n = write(fd, p, len);
        if (n < 0)
        {
            if (errno == EINTR)
            {
                continue;
            }
            return -1;
        }
        p += (size_t)n;
        len -= (size_t)n;
    }
    return 0;
}

/* Make the rename itself durable. Some file systems refuse fsync on a directory; the new
 * content is complete either way, so failures here are not reported. */
static void sync_parent(const char *path)
{
    const char *slash = strrchr(path, '/');
    char *dir = NULL;
    if (slash == NULL)
    {
        dir = malloc(2);
        if (dir != NULL)
        {
            memcpy(dir, ".", 2);
        }
    }
    else
    {
        size_t n = slash == path ? 1u : (size_t)(slash - path);
        dir = malloc(n + 1u);
        if (dir != NULL)
        {
            memcpy(dir, path, n);
            dir[n] = '\0';
        }
    }
    if (dir == NULL)
    {
        return;
    }
    int fd = open(dir, O_RDONLY | O_DIRECTORY);
    if (fd >= 0)
    {
        (void)fsync(fd);
        (void)close(fd);
    }
    free(dir);
}

int atomic_write_file(const char *path, const void *data, size_t len, char *err, size_t errlen)
{
    if (path == NULL || path[0] == '\0' || (data == NULL && len > 0))
    {
        set_err(err, errlen, "%s: invalid argument", path == NULL ? "(null)" : path);
        return -1;
    }
    size_t n = strlen(path);
    char *tmp = malloc(n + sizeof TMP_SUFFIX);
    if (tmp == NULL)
    {
        set_err(err, errlen, "%s: out of memory", path);
        return -1;
    }
    memcpy(tmp, path, n);
    memcpy(tmp + n, TMP_SUFFIX, sizeof TMP_SUFFIX);

    int fd = mkstemp(tmp);
    if (fd < 0)
    {
        set_err(err, errlen, "%s: cannot create a temporary file beside it: %s", path,
                strerror(errno));
        free(tmp);
        return -1;
    }
    mode_t mask = umask(0);
    (void)umask(mask);
    const char *what = NULL;
    if (write_all(fd, data, len) != 0)
    {
        what = "cannot write";
    }
    else if (fchmod(fd, (mode_t)(0666 & ~mask)) != 0)
    {
        what = "cannot set the mode";
    }
    else if (fsync(fd) != 0)
    {
        what = "cannot sync";
    }
    int saved = errno;
    if (close(fd) != 0 && what == NULL)
    {
        what = "cannot close";
        saved = errno;
    }
    if (what == NULL && rename(tmp, path) != 0)
    {
        what = "cannot rename the temporary file onto it";
        saved = errno;
    }
    if (what != NULL)
    {
        (void)unlink(tmp);
        set_err(err, errlen, "%s: %s: %s", path, what, strerror(saved));
        free(tmp);
        return -1;
    }
    free(tmp);
    sync_parent(path);
    return 0;
}

/* atomic_file.h: transitional. The output writer is cli.h (cli_write_set, cli_write_file);
 * this declaration keeps the programs that still call atomic_write_file building until they
 * adopt cli.h, then it goes. It is a set of one file (cli.h's rules: special targets written
 * into, symbolic links written through, parents created), implemented in cli.c.
 *
 * Returns 0 on success; -1 with a one-line "path: what failed: reason" in err. */
#ifndef ATOMIC_FILE_H
#define ATOMIC_FILE_H

#include <stddef.h>

int atomic_write_file(const char *path, const void *data, size_t len, char *err, size_t errlen);

#endif /* ATOMIC_FILE_H */

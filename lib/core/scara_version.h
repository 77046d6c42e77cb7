/* scara_version.h: the release of the scara-mtp libraries and the identity of this build.
 *
 * SCARA_VERSION is the one place the release is written (the Makefile reads it from here: the
 * shared libraries' names, the pkg-config files, the Python packages' wheels). A build also
 * has an identity, so that results can be tied to the code that made them (scara-batch skips
 * a task only when the plan on disk came from the same build): the Makefile hashes what
 * decides what the library computes (tools/setup/build_id.sh: every source and header of
 * lib/, the compiler's version, the compile flags, the versions of NLopt, SUNDIALS and
 * cJSON) and compiles it in as SCARA_BUILD_ID.
 *
 * No state, no heap: the string is a constant of the image (also on Cortex-M).
 */
#ifndef SCARA_VERSION_H
#define SCARA_VERSION_H

#define SCARA_VERSION_MAJOR 0
#define SCARA_VERSION_MINOR 1
#define SCARA_VERSION_PATCH 0
#define SCARA_VERSION       "0.1.0"

/* "0.1.0+3f5c0e2a9b7d41c6": SCARA_VERSION, "+", the build identity (16 lower-case hex digits
 * of a SHA-256; "unknown" when compiled without the Makefile's SCARA_BUILD_ID). Static
 * storage; thread-safe. */
const char *scara_version_str(void);

#endif /* SCARA_VERSION_H */

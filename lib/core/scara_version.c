/* scara_version.c: see scara_version.h. */
#include "scara_version.h"

/* The Makefile passes SCARA_BUILD_ID as a string literal (-DSCARA_BUILD_ID="\"...\""). */
#ifndef SCARA_BUILD_ID
#define SCARA_BUILD_ID "unknown"
#endif

const char *scara_version_str(void)
{
    return SCARA_VERSION "+" SCARA_BUILD_ID;
}

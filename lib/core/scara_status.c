#include "scara_status.h"

const char *scara_status_str(scara_status_t status)
{
    static const char *const names[] = {
        "ok",
        "invalid argument",
        "non-finite number",
        "unreachable point",
        "near-singular configuration",
        "capacity exceeded",
        "path not usable",
        "malformed data",
        "unsupported version",
        "truncated data",
        "checksum mismatch",
        "value out of encodable range",
        "i/o error",
        "infeasible limits",
        "not converged",
        "internal error",
    };
    /* one string per status, SCARA_OK down to the last before the sentinel */
    _Static_assert(sizeof names / sizeof names[0] == (unsigned)-SCARA_STATUS_LAST,
                   "scara_status_str: a status without its string, or a string too many");
    int index = -(int)status;
    if (index < 0 || index >= (int)(sizeof names / sizeof names[0]))
    {
        return "unknown status";
    }
    return names[index];
}

/* scara_task.c: strict reader of "scara-task/1" files (rules: tools/tasks/README.md).
 *
 * Two passes. First a strict RFC 8259 + UTF-8 scan of the raw text, because cJSON is lenient
 * where Python's json module is not (it accepts 01, 1., a BOM, trailing garbage, raw control
 * characters, invalid UTF-8, and cuts strings at \u0000): without the scan the C and Python
 * readers would disagree on such files. Then cJSON builds the tree, and a walk checks every
 * key against the README and fills the structs.
 */
#include "scara_task.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FIELD_LEN 160
_Static_assert(sizeof(((scara_task_error_t *)0)->field) == FIELD_LEN, "field size");

/* Deeper nesting is invalid JSON here (cJSON's own limit is 1000; a valid task needs 4). */
#define JSON_MAX_DEPTH        512
/* cJSON parses number literals through a 64-byte buffer: longer ones would be misread. */
#define JSON_MAX_NUMBER_CHARS 63

#ifdef SCARA_USE_FLOAT
#define REAL_MAX ((double)FLT_MAX)
#else
#define REAL_MAX DBL_MAX
#endif

#if SCARA_SPLINE_MAX_POINTS < 32
#error "the task format allows 32 spline points: SCARA_SPLINE_MAX_POINTS must be >= 32"
#endif

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#else
#define PRINTF_LIKE(f, a)
#endif

/* ------------------------------------------------------------------------------------ */
/* Errors                                                                               */

static void set_error(scara_task_error_t *err, const char *field, const char *fmt, ...) PRINTF_LIKE(3, 4);

static void set_error(scara_task_error_t *err, const char *field, const char *fmt, ...)
{
    va_list ap;
    if (err == NULL)
    {
        return;
    }
    snprintf(err->field, sizeof err->field, "%s", field);
    va_start(ap, fmt);
    vsnprintf(err->reason, sizeof err->reason, fmt, ap);
    va_end(ap);
}

int scara_task_error_format(const scara_task_error_t *err, const char *file, char *buf, size_t len)
{
    if (err == NULL || (buf == NULL && len != 0))
    {
        return -1;
    }
    if (file == NULL)
    {
        return snprintf(buf, len, "%s: %s", err->field, err->reason);
    }
    return snprintf(buf, len, "%s: %s: %s", file, err->field, err->reason);
}

/* ------------------------------------------------------------------------------------ */
/* Pass 1: strict JSON and UTF-8                                                        */

typedef struct
{
    const unsigned char *s;
    size_t len;
    size_t pos;      /* on failure: where the problem is */
    const char *why; /* on failure: what it is */
} json_scan_t;

static int scan_fail(json_scan_t *sc, const char *why)
{
    sc->why = why;
    return 0;
}

/* JSON whitespace is exactly these four (cJSON would skip any byte <= 32). */
static void scan_ws(json_scan_t *sc)
{
    while (sc->pos < sc->len)
    {
        unsigned char ch = sc->s[sc->pos];
        if (ch != ' ' && ch != '\t' && ch != '\n' && ch != '\r')
        {
            break;
        }
        ++sc->pos;
    }
}

static int is_digit(unsigned char ch)
{
    return ch >= '0' && ch <= '9';
}

static int hex_value(unsigned char ch)
{
    if (ch >= '0' && ch <= '9')
    {
        return ch - '0';
    }
    if (ch >= 'a' && ch <= 'f')
    {
        return ch - 'a' + 10;
    }
    if (ch >= 'A' && ch <= 'F')
    {
        return ch - 'A' + 10;
    }
    return -1;
}

/* Reads the 4 hex digits after "\u" at sc->pos; -1 if they are not 4 hex digits. */
static long scan_hex4(json_scan_t *sc)
{
    long v = 0;
    unsigned k;
    if (sc->len - sc->pos < 4)
    {
        return -1;
    }
    for (k = 0; k < 4; ++k)
    {
        int h = hex_value(sc->s[sc->pos + k]);
        if (h < 0)
        {
            return -1;
        }
        v = v * 16 + h;
    }
    sc->pos += 4;
    return v;
}

/* One UTF-8 sequence at sc->pos (a byte >= 0x80): the shortest form of a scalar value, as
 * Python's strict UTF-8 decoder requires (no overlongs, no surrogates, <= U+10FFFF). */
static int scan_utf8(json_scan_t *sc)
{
    const unsigned char *p = sc->s + sc->pos;
    size_t left = sc->len - sc->pos;
    unsigned char lo = 0x80, hi = 0xBF;
    size_t n, k;
    unsigned char b0 = p[0];

    if (b0 >= 0xC2 && b0 <= 0xDF)
    {
        n = 2;
    }
    else if (b0 >= 0xE0 && b0 <= 0xEF)
    {
        n = 3;
        lo = b0 == 0xE0 ? 0xA0 : 0x80;
        hi = b0 == 0xED ? 0x9F : 0xBF;
    }
    else if (b0 >= 0xF0 && b0 <= 0xF4)
    {
        n = 4;
        lo = b0 == 0xF0 ? 0x90 : 0x80;
        hi = b0 == 0xF4 ? 0x8F : 0xBF;
    }
    else
    {
        return scan_fail(sc, "invalid UTF-8");
    }
    if (left < n)
    {
        return scan_fail(sc, "invalid UTF-8");
    }
    for (k = 1; k < n; ++k)
    {
        unsigned char b = p[k];
        unsigned char l = k == 1 ? lo : 0x80, h = k == 1 ? hi : 0xBF;
        if (b < l || b > h)
        {
            return scan_fail(sc, "invalid UTF-8");
        }
    }
    sc->pos += n;
    return 1;
}

static int scan_string(json_scan_t *sc)
{
    ++sc->pos; /* opening quote */
    for (;;)
    {
        unsigned char ch;
        if (sc->pos >= sc->len)
        {
            return scan_fail(sc, "unterminated string");
        }
        ch = sc->s[sc->pos];
        if (ch == '"')
        {
            ++sc->pos;
            return 1;
        }
        if (ch < 0x20)
        {
            return scan_fail(sc, "control character in a string (must be escaped)");
        }
        if (ch >= 0x80)
        {
            if (!scan_utf8(sc))
            {
                return 0;
            }
            continue;
        }
        if (ch != '\\')
        {
            ++sc->pos;
            continue;
        }
        {
            size_t esc = sc->pos;
            long cp;
            ++sc->pos;
            if (sc->pos >= sc->len)
            {
                return scan_fail(sc, "unterminated string");
            }
            ch = sc->s[sc->pos++];
            if (strchr("\"\\/bfnrt", ch) != NULL && ch != '\0')
            {
                continue;
            }
            if (ch != 'u')
            {
                sc->pos = esc;
                return scan_fail(sc, "invalid escape");
            }
            cp = scan_hex4(sc);
            if (cp < 0)
            {
                sc->pos = esc;
                return scan_fail(sc, "invalid \\u escape");
            }
            if (cp == 0)
            {
                /* cJSON would cut the string there: a key "R\u0000x" would read as "R". */
                sc->pos = esc;
                return scan_fail(sc, "\\u0000 is not allowed");
            }
            if (cp >= 0xDC00 && cp <= 0xDFFF)
            {
                sc->pos = esc;
                return scan_fail(sc, "unpaired surrogate escape");
            }
            if (cp >= 0xD800 && cp <= 0xDBFF)
            {
                long lo;
                if (sc->len - sc->pos < 2 || sc->s[sc->pos] != '\\' || sc->s[sc->pos + 1] != 'u')
                {
                    sc->pos = esc;
                    return scan_fail(sc, "unpaired surrogate escape");
                }
                sc->pos += 2;
                lo = scan_hex4(sc);
                if (lo < 0xDC00 || lo > 0xDFFF)
                {
                    sc->pos = esc;
                    return scan_fail(sc, "unpaired surrogate escape");
                }
            }
        }
    }
}

static int scan_number(json_scan_t *sc)
{
    size_t start = sc->pos;
    const unsigned char *s = sc->s;
    if (s[sc->pos] == '-')
    {
        ++sc->pos;
        if (sc->pos < sc->len && s[sc->pos] == 'I')
        {
            sc->pos = start;
            return scan_fail(sc, "-Infinity is not JSON");
        }
    }
    if (sc->pos >= sc->len || !is_digit(s[sc->pos]))
    {
        return scan_fail(sc, "invalid number");
    }
    if (s[sc->pos] == '0')
    {
        ++sc->pos;
        if (sc->pos < sc->len && is_digit(s[sc->pos]))
        {
            return scan_fail(sc, "leading zero in a number");
        }
    }
    else
    {
        while (sc->pos < sc->len && is_digit(s[sc->pos]))
        {
            ++sc->pos;
        }
    }
    if (sc->pos < sc->len && s[sc->pos] == '.')
    {
        ++sc->pos;
        if (sc->pos >= sc->len || !is_digit(s[sc->pos]))
        {
            return scan_fail(sc, "digit expected after '.'");
        }
        while (sc->pos < sc->len && is_digit(s[sc->pos]))
        {
            ++sc->pos;
        }
    }
    if (sc->pos < sc->len && (s[sc->pos] == 'e' || s[sc->pos] == 'E'))
    {
        ++sc->pos;
        if (sc->pos < sc->len && (s[sc->pos] == '+' || s[sc->pos] == '-'))
        {
            ++sc->pos;
        }
        if (sc->pos >= sc->len || !is_digit(s[sc->pos]))
        {
            return scan_fail(sc, "digit expected in the exponent");
        }
        while (sc->pos < sc->len && is_digit(s[sc->pos]))
        {
            ++sc->pos;
        }
    }
    if (sc->pos - start > JSON_MAX_NUMBER_CHARS)
    {
        sc->pos = start;
        return scan_fail(sc, "number longer than 63 characters");
    }
    return 1;
}

static int scan_literal(json_scan_t *sc, const char *word)
{
    size_t n = strlen(word);
    if (sc->len - sc->pos < n || memcmp(sc->s + sc->pos, word, n) != 0)
    {
        return scan_fail(sc, "unexpected character");
    }
    sc->pos += n;
    return 1;
}

static int scan_value(json_scan_t *sc, unsigned depth);

/* Objects and arrays: the element list between the brackets. */
static int scan_container(json_scan_t *sc, unsigned depth)
{
    int is_object = sc->s[sc->pos] == '{';
    unsigned char close = is_object ? '}' : ']';
    if (depth >= JSON_MAX_DEPTH)
    {
        return scan_fail(sc, "nesting deeper than 512 levels");
    }
    ++sc->pos;
    scan_ws(sc);
    if (sc->pos < sc->len && sc->s[sc->pos] == close)
    {
        ++sc->pos;
        return 1;
    }
    for (;;)
    {
        scan_ws(sc);
        if (is_object)
        {
            if (sc->pos >= sc->len)
            {
                return scan_fail(sc, "unexpected end of file");
            }
            if (sc->s[sc->pos] != '"')
            {
                return scan_fail(sc, "expected a key in double quotes");
            }
            if (!scan_string(sc))
            {
                return 0;
            }
            scan_ws(sc);
            if (sc->pos >= sc->len)
            {
                return scan_fail(sc, "unexpected end of file");
            }
            if (sc->s[sc->pos] != ':')
            {
                return scan_fail(sc, "expected ':'");
            }
            ++sc->pos;
        }
        if (!scan_value(sc, depth + 1))
        {
            return 0;
        }
        scan_ws(sc);
        if (sc->pos >= sc->len)
        {
            return scan_fail(sc, "unexpected end of file");
        }
        if (sc->s[sc->pos] == ',')
        {
            ++sc->pos;
            continue;
        }
        if (sc->s[sc->pos] == close)
        {
            ++sc->pos;
            return 1;
        }
        return scan_fail(sc, is_object ? "expected ',' or '}'" : "expected ',' or ']'");
    }
}

static int scan_value(json_scan_t *sc, unsigned depth)
{
    unsigned char ch;
    scan_ws(sc);
    if (sc->pos >= sc->len)
    {
        return scan_fail(sc, "unexpected end of file");
    }
    ch = sc->s[sc->pos];
    switch (ch)
    {
    case '{':
    case '[':
        return scan_container(sc, depth);
    case '"':
        return scan_string(sc);
    case 't':
        return scan_literal(sc, "true");
    case 'f':
        return scan_literal(sc, "false");
    case 'n':
        return scan_literal(sc, "null");
    case 'N':
        return scan_fail(sc, "NaN is not JSON");
    case 'I':
        return scan_fail(sc, "Infinity is not JSON");
    default:
        if (ch == '-' || is_digit(ch))
        {
            return scan_number(sc);
        }
        return scan_fail(sc, ch == '\'' ? "strings need double quotes" : "unexpected character");
    }
}

/* 1-based line, and column in characters (UTF-8 lead bytes), as Python's json reports. */
static void text_position(const unsigned char *s, size_t pos, unsigned long *line, unsigned long *col)
{
    size_t i;
    *line = 1;
    *col = 1;
    for (i = 0; i < pos; ++i)
    {
        if (s[i] == '\n')
        {
            ++*line;
            *col = 1;
        }
        else if ((s[i] & 0xC0) != 0x80)
        {
            ++*col;
        }
    }
}

static int json_strict_check(const char *text, size_t len, scara_task_error_t *err)
{
    json_scan_t sc;
    unsigned long line, col;
    sc.s = (const unsigned char *)text;
    sc.len = len;
    sc.pos = 0;
    sc.why = NULL;

    if (len >= 3 && memcmp(text, "\xEF\xBB\xBF", 3) == 0)
    {
        scan_fail(&sc, "byte order mark (BOM) is not allowed");
    }
    else
    {
        scan_ws(&sc);
        if (sc.pos == len)
        {
            set_error(err, "$", "empty file (no JSON value)");
            return 0;
        }
        if (scan_value(&sc, 0))
        {
            scan_ws(&sc);
            if (sc.pos == len)
            {
                return 1;
            }
            scan_fail(&sc, "extra data after the JSON value");
        }
    }
    if (sc.pos >= len)
    {
        sc.why = "unexpected end of file (truncated?)"; /* clearer than what was expected */
    }
    text_position(sc.s, sc.pos, &line, &col);
    if (strcmp(sc.why, "unexpected character") == 0)
    {
        unsigned char ch = sc.s[sc.pos];
        if (ch > 0x20 && ch < 0x7F)
        {
            set_error(err, "$", "invalid JSON at line %lu, column %lu: unexpected character '%c'", line, col,
                      (char)ch);
        }
        else
        {
            set_error(err, "$", "invalid JSON at line %lu, column %lu: unexpected byte 0x%02X", line, col,
                      (unsigned)ch);
        }
        return 0;
    }
    set_error(err, "$", "invalid JSON at line %lu, column %lu: %s", line, col, sc.why);
    return 0;
}

/* ------------------------------------------------------------------------------------ */
/* Pass 2: the tree                                                                     */

typedef struct
{
    scara_task_error_t *err;
    scara_model_t model;
    unsigned n; /* joint count */
} ctx_t;

static scara_status_t fail(ctx_t *c, const char *path, const char *fmt, ...) PRINTF_LIKE(3, 4);

static scara_status_t fail(ctx_t *c, const char *path, const char *fmt, ...)
{
    va_list ap;
    snprintf(c->err->field, sizeof c->err->field, "%s", path);
    va_start(ap, fmt);
    vsnprintf(c->err->reason, sizeof c->err->reason, fmt, ap);
    va_end(ap);
    return SCARA_E_FORMAT;
}

/* Appends src to out[len..FIELD_LEN), cutting; control characters of keys become '?' so
 * that the message stays one line. */
static size_t path_append(char *out, size_t len, const char *src)
{
    for (; *src != '\0' && len + 1 < FIELD_LEN; ++src)
    {
        unsigned char ch = (unsigned char)*src;
        out[len++] = (ch < 0x20 || ch == 0x7F) ? '?' : (char)ch;
    }
    out[len] = '\0';
    return len;
}

/* out = parent.key (or key at the top level). */
static void path_key(char out[FIELD_LEN], const char *parent, const char *key)
{
    size_t len = path_append(out, 0, parent);
    if (len > 0)
    {
        len = path_append(out, len, ".");
    }
    path_append(out, len, key);
}

/* out = parent[index]. */
static void path_index(char out[FIELD_LEN], const char *parent, unsigned index)
{
    char idx[24];
    size_t len = path_append(out, 0, parent);
    snprintf(idx, sizeof idx, "[%u]", index);
    path_append(out, len, idx);
}

/* The first key that repeats an earlier sibling, anywhere in the tree (cJSON keeps both). */
static scara_status_t find_duplicate(ctx_t *c, const cJSON *item, const char *path)
{
    const cJSON *child;
    unsigned index = 0;
    char sub[FIELD_LEN];
    for (child = item->child; child != NULL; child = child->next, ++index)
    {
        scara_status_t st;
        if (cJSON_IsObject(item))
        {
            const cJSON *prev;
            path_key(sub, path, child->string);
            for (prev = item->child; prev != child; prev = prev->next)
            {
                if (strcmp(prev->string, child->string) == 0)
                {
                    return fail(c, sub, "duplicate key");
                }
            }
        }
        else
        {
            path_index(sub, path, index);
        }
        st = find_duplicate(c, child, sub);
        if (st != SCARA_OK)
        {
            return st;
        }
    }
    return SCARA_OK;
}

static int in_list(const char *key, const char *const *list)
{
    for (; *list != NULL; ++list)
    {
        if (strcmp(key, *list) == 0)
        {
            return 1;
        }
    }
    return 0;
}

/* Every key of obj must be in allowed (a NULL-terminated list). */
static scara_status_t check_keys(ctx_t *c, const cJSON *obj, const char *path, const char *const *allowed)
{
    const cJSON *child;
    char sub[FIELD_LEN];
    for (child = obj->child; child != NULL; child = child->next)
    {
        if (!in_list(child->string, allowed))
        {
            path_key(sub, path, child->string);
            return fail(c, sub, "unknown key");
        }
    }
    return SCARA_OK;
}

static const cJSON *member(const cJSON *obj, const char *key)
{
    return cJSON_GetObjectItemCaseSensitive(obj, key); /* plain GetObjectItem ignores case */
}

/* obj.key as an object; absent: "required" if required, else *out = NULL. */
static scara_status_t get_object(ctx_t *c, const cJSON *obj, const char *parent, const char *key,
                                 int required, const cJSON **out)
{
    char path[FIELD_LEN];
    const cJSON *v = member(obj, key);
    *out = NULL;
    path_key(path, parent, key);
    if (v == NULL)
    {
        return required ? fail(c, path, "required") : SCARA_OK;
    }
    if (!cJSON_IsObject(v))
    {
        return fail(c, path, "must be an object");
    }
    *out = v;
    return SCARA_OK;
}

/* obj.key as one of choices (NULL-terminated); absent: "required" if required, else
 * *index keeps its default. */
static scara_status_t get_choice(ctx_t *c, const cJSON *obj, const char *parent, const char *key,
                                 int required, const char *const *choices, const char *expected,
                                 unsigned *index)
{
    char path[FIELD_LEN];
    const cJSON *v = member(obj, key);
    unsigned i;
    path_key(path, parent, key);
    if (v == NULL)
    {
        return required ? fail(c, path, "required") : SCARA_OK;
    }
    if (!cJSON_IsString(v))
    {
        return fail(c, path, "must be a string: %s", expected);
    }
    for (i = 0; choices[i] != NULL; ++i)
    {
        if (strcmp(v->valuestring, choices[i]) == 0)
        {
            *index = i;
            return SCARA_OK;
        }
    }
    return fail(c, path, "must be %s", expected);
}

typedef enum
{
    NUM_ANY, /* any finite number */
    NUM_GT0, /* > 0 */
    NUM_GE0  /* >= 0 */
} num_rule_t;

static scara_status_t check_number(ctx_t *c, const cJSON *v, const char *path, num_rule_t rule, double *out)
{
    double x;
    if (!cJSON_IsNumber(v)) /* false for true/false/null/strings: booleans are no numbers */
    {
        return fail(c, path, "must be a number");
    }
    x = v->valuedouble;
    /* Literals beyond the double range (1e400) parse as infinities; !(<=) also catches NaN. */
    if (!(fabs(x) <= REAL_MAX))
    {
        return fail(c, path, "must be finite");
    }
    if (rule == NUM_GT0 && !(x > 0.0))
    {
        return fail(c, path, "must be > 0");
    }
    if (rule == NUM_GE0 && !(x >= 0.0))
    {
        return fail(c, path, "must be >= 0");
    }
    *out = x;
    return SCARA_OK;
}

/* obj.key as a number; absent: "required" if required, else *present = 0, *out unchanged. */
static scara_status_t get_number(ctx_t *c, const cJSON *obj, const char *parent, const char *key,
                                 num_rule_t rule, int required, scara_real_t *out, int *present)
{
    char path[FIELD_LEN];
    const cJSON *v = member(obj, key);
    double x = 0.0;
    scara_status_t st;
    path_key(path, parent, key);
    if (present != NULL)
    {
        *present = v != NULL;
    }
    if (v == NULL)
    {
        return required ? fail(c, path, "required") : SCARA_OK;
    }
    st = check_number(c, v, path, rule, &x);
    if (st == SCARA_OK)
    {
        *out = (scara_real_t)x;
    }
    return st;
}

/* obj.key as an integer in lo..hi (5000 and 5000.0 are both integers). */
static scara_status_t get_integer(ctx_t *c, const cJSON *obj, const char *parent, const char *key,
                                  unsigned lo, unsigned hi, unsigned *out, int *present)
{
    char path[FIELD_LEN];
    const cJSON *v = member(obj, key);
    double x = 0.0;
    scara_status_t st;
    path_key(path, parent, key);
    *present = v != NULL;
    if (v == NULL)
    {
        return SCARA_OK;
    }
    st = check_number(c, v, path, NUM_ANY, &x);
    if (st != SCARA_OK)
    {
        return st;
    }
    if (floor(x) != x)
    {
        return fail(c, path, "must be an integer");
    }
    if (x < (double)lo || x > (double)hi)
    {
        return hi == lo + 1 ? fail(c, path, "must be %u or %u", lo, hi)
                            : fail(c, path, "must be in %u..%u", lo, hi);
    }
    *out = (unsigned)x;
    return SCARA_OK;
}

/* obj.key as an array of exactly n numbers ("per joint"). */
static scara_status_t get_joint_array(ctx_t *c, const cJSON *obj, const char *parent, const char *key,
                                      num_rule_t rule, int required, scara_real_t out[SCARA_MAX_JOINTS],
                                      int *present)
{
    char path[FIELD_LEN], sub[FIELD_LEN];
    const cJSON *v = member(obj, key);
    const cJSON *e;
    scara_real_t tmp[SCARA_MAX_JOINTS];
    unsigned i = 0;
    int size;
    path_key(path, parent, key);
    if (present != NULL)
    {
        *present = v != NULL;
    }
    if (v == NULL)
    {
        return required ? fail(c, path, "required") : SCARA_OK;
    }
    if (!cJSON_IsArray(v))
    {
        return fail(c, path, "must be an array of %u numbers (one per joint)", c->n);
    }
    size = cJSON_GetArraySize(v);
    if (size != (int)c->n)
    {
        return fail(c, path, "must have %u entries (one per joint), has %d", c->n, size);
    }
    for (e = v->child; e != NULL; e = e->next, ++i)
    {
        double x = 0.0;
        scara_status_t st;
        path_index(sub, path, i);
        st = check_number(c, e, sub, rule, &x);
        if (st != SCARA_OK)
        {
            return st;
        }
        tmp[i] = (scara_real_t)x;
    }
    for (i = 0; i < c->n; ++i)
    {
        out[i] = tmp[i];
    }
    return SCARA_OK;
}

/* ------------------------------------------------------------------------------------ */
/* Sections                                                                             */

#define TRY(expr)                                                                                            \
    do                                                                                                       \
    {                                                                                                        \
        scara_status_t try_st_ = (expr);                                                                     \
        if (try_st_ != SCARA_OK)                                                                             \
        {                                                                                                    \
            return try_st_;                                                                                  \
        }                                                                                                    \
    } while (0)

/* What the robot section leaves for after the motors (links need the gears). */
typedef struct
{
    int has_links;
    scara_link_t links[2];
    int has_rotor_inertia;
    scara_real_t rotor_inertia[SCARA_MAX_JOINTS];
} robot_extra_t;

static scara_status_t read_friction(ctx_t *c, const cJSON *robot, scara_robot_t *r)
{
    static const char *const keys[] = {"viscous", "coulomb", "smoothing", NULL};
    const cJSON *f;
    TRY(get_object(c, robot, "robot", "friction", 1, &f));
    TRY(check_keys(c, f, "robot.friction", keys));
    TRY(get_joint_array(c, f, "robot.friction", "viscous", NUM_GE0, 1, r->fv, NULL));
    TRY(get_joint_array(c, f, "robot.friction", "coulomb", NUM_GE0, 1, r->fs, NULL));
    TRY(get_number(c, f, "robot.friction", "smoothing", NUM_GT0, 1, &r->eps_v, NULL));
    return SCARA_OK;
}

static scara_status_t read_base_params(ctx_t *c, const cJSON *bp, scara_robot_t *r)
{
    static const char *const keys[] = {"ZZ1R", "ZZ2", "l1MX2", "l1MY2", "Ia", NULL};
    const char *p = "robot.base_params";
    TRY(check_keys(c, bp, p, keys));
    TRY(get_number(c, bp, p, "ZZ1R", NUM_GT0, 1, &r->zz1r, NULL));
    TRY(get_number(c, bp, p, "ZZ2", NUM_GT0, 1, &r->zz2, NULL));
    TRY(get_number(c, bp, p, "l1MX2", NUM_ANY, 1, &r->l1mx2, NULL));
    TRY(get_number(c, bp, p, "l1MY2", NUM_ANY, 1, &r->l1my2, NULL));
    TRY(get_joint_array(c, bp, p, "Ia", NUM_GE0, 0, r->ia, NULL));
    return SCARA_OK;
}

static scara_status_t read_links(ctx_t *c, const cJSON *links, robot_extra_t *x)
{
    static const char *const keys[] = {"mass", "com", "izz", NULL};
    char path[FIELD_LEN];
    const cJSON *e;
    unsigned i = 0;
    if (!cJSON_IsArray(links))
    {
        return fail(c, "robot.links", "must be an array of 2 link objects");
    }
    if (cJSON_GetArraySize(links) != 2)
    {
        return fail(c, "robot.links", "must have exactly 2 entries (the planar links), has %d",
                    cJSON_GetArraySize(links));
    }
    for (e = links->child; e != NULL; e = e->next, ++i)
    {
        path_index(path, "robot.links", i);
        if (!cJSON_IsObject(e))
        {
            return fail(c, path, "must be an object");
        }
        TRY(check_keys(c, e, path, keys));
        TRY(get_number(c, e, path, "mass", NUM_GT0, 1, &x->links[i].mass, NULL));
        TRY(get_number(c, e, path, "com", NUM_GE0, 1, &x->links[i].com, NULL));
        TRY(get_number(c, e, path, "izz", NUM_GE0, 1, &x->links[i].izz, NULL));
    }
    x->has_links = 1;
    return SCARA_OK;
}

static scara_status_t read_robot(ctx_t *c, const cJSON *root, scara_robot_t *r, robot_extra_t *x)
{
    static const char *const keys[] = {"model",         "l1", "l2", "base_params", "links", "friction",
                                       "rotor_inertia", "m3", "g",  NULL};
    static const char *const models[] = {"scara2r", "scara_rrp", NULL};
    const cJSON *robot, *bp, *links;
    unsigned model = 0;

    TRY(get_object(c, root, "", "robot", 1, &robot));
    TRY(check_keys(c, robot, "robot", keys));
    TRY(get_choice(c, robot, "robot", "model", 1, models, "\"scara2r\" or \"scara_rrp\"", &model));
    c->model = model == 1 ? SCARA_MODEL_RRP : SCARA_MODEL_2R;
    c->n = model == 1 ? 3u : 2u;
    r->model = c->model;
    r->n_joints = c->n;
    if (c->model == SCARA_MODEL_2R)
    {
        if (member(robot, "m3") != NULL)
        {
            return fail(c, "robot.m3", "unknown key (scara_rrp only)");
        }
        if (member(robot, "g") != NULL)
        {
            return fail(c, "robot.g", "unknown key (scara_rrp only)");
        }
    }
    TRY(get_number(c, robot, "robot", "l1", NUM_GT0, 1, &r->l1, NULL));
    TRY(get_number(c, robot, "robot", "l2", NUM_GT0, 1, &r->l2, NULL));

    bp = member(robot, "base_params");
    links = member(robot, "links");
    if (bp != NULL && links != NULL)
    {
        return fail(c, "robot.links", "not allowed together with base_params (give one)");
    }
    if (bp == NULL && links == NULL)
    {
        return fail(c, "robot.base_params", "required (or links)");
    }
    if (bp != NULL)
    {
        if (member(robot, "rotor_inertia") != NULL)
        {
            return fail(c, "robot.rotor_inertia", "allowed only with links (use base_params.Ia)");
        }
        if (!cJSON_IsObject(bp))
        {
            return fail(c, "robot.base_params", "must be an object");
        }
        TRY(read_base_params(c, bp, r));
    }
    else
    {
        TRY(read_links(c, links, x));
        TRY(get_joint_array(c, robot, "robot", "rotor_inertia", NUM_GE0, 0, x->rotor_inertia,
                            &x->has_rotor_inertia));
    }
    if (c->model == SCARA_MODEL_RRP)
    {
        int has_g = 0;
        TRY(get_number(c, robot, "robot", "m3", NUM_GT0, 1, &r->m3, NULL));
        TRY(get_number(c, robot, "robot", "g", NUM_GT0, 0, &r->g, &has_g));
        if (!has_g)
        {
            r->g = SCARA_R(9.81);
        }
    }
    return read_friction(c, robot, r);
}

/* A motor limit: absent or null means not enforced. */
static scara_status_t get_motor_limit(ctx_t *c, const cJSON *m, const char *parent, const char *key,
                                      scara_real_t *out)
{
    const cJSON *v = member(m, key);
    if (v == NULL || cJSON_IsNull(v))
    {
        *out = SCARA_NO_LIMIT;
        return SCARA_OK;
    }
    return get_number(c, m, parent, key, NUM_GT0, 1, out, NULL);
}

static scara_status_t read_motors(ctx_t *c, const cJSON *root, scara_task_t *t)
{
    static const char *const keys[] = {"R",     "L",     "Kt",     "Kb",        "gear",
                                       "U_max", "I_max", "dI_max", "I_rms_max", NULL};
    char path[FIELD_LEN];
    const cJSON *motors = member(root, "motors");
    const cJSON *e;
    unsigned i = 0;
    if (motors == NULL)
    {
        return fail(c, "motors", "required");
    }
    if (!cJSON_IsArray(motors))
    {
        return fail(c, "motors", "must be an array of %u motor objects (one per joint)", c->n);
    }
    if (cJSON_GetArraySize(motors) != (int)c->n)
    {
        return fail(c, "motors", "must have %u entries (one per joint), has %d", c->n,
                    cJSON_GetArraySize(motors));
    }
    for (e = motors->child; e != NULL; e = e->next, ++i)
    {
        scara_motor_t *m = &t->problem.motors[i];
        scara_limits_t *l = &t->problem.limits;
        path_index(path, "motors", i);
        if (!cJSON_IsObject(e))
        {
            return fail(c, path, "must be an object");
        }
        TRY(check_keys(c, e, path, keys));
        TRY(get_number(c, e, path, "R", NUM_GT0, 1, &m->r, NULL));
        TRY(get_number(c, e, path, "L", NUM_GE0, 1, &m->l, NULL));
        TRY(get_number(c, e, path, "Kt", NUM_GT0, 1, &m->kt, NULL));
        TRY(get_number(c, e, path, "Kb", NUM_GT0, 1, &m->kb, NULL));
        TRY(get_number(c, e, path, "gear", NUM_GT0, 1, &m->gear, NULL));
        TRY(get_motor_limit(c, e, path, "U_max", &l->u_max[i]));
        TRY(get_motor_limit(c, e, path, "I_max", &l->i_max[i]));
        TRY(get_motor_limit(c, e, path, "dI_max", &l->di_max[i]));
        TRY(get_motor_limit(c, e, path, "I_rms_max", &l->i_rms_max[i]));
    }
    return SCARA_OK;
}

static scara_status_t read_limits(ctx_t *c, const cJSON *root, scara_limits_t *l)
{
    static const char *const keys[] = {"qd_max", "q_min", "q_max", "qdd_max", "qddd_max", NULL};
    const cJSON *lim;
    int has_min = 0, has_max = 0;
    unsigned i;
    TRY(get_object(c, root, "", "limits", 1, &lim));
    TRY(check_keys(c, lim, "limits", keys));
    TRY(get_joint_array(c, lim, "limits", "qd_max", NUM_GT0, 1, l->qd_max, NULL));
    TRY(get_joint_array(c, lim, "limits", "q_min", NUM_ANY, 0, l->q_min, &has_min));
    TRY(get_joint_array(c, lim, "limits", "q_max", NUM_ANY, 0, l->q_max, &has_max));
    TRY(get_joint_array(c, lim, "limits", "qdd_max", NUM_GT0, 0, l->qdd_max, NULL));
    TRY(get_joint_array(c, lim, "limits", "qddd_max", NUM_GT0, 0, l->qddd_max, NULL));
    if (has_min && has_max)
    {
        for (i = 0; i < c->n; ++i)
        {
            if (!(l->q_min[i] < l->q_max[i]))
            {
                char path[FIELD_LEN];
                path_index(path, "limits.q_max", i);
                return fail(c, path, "must be > q_min[%u]", i);
            }
        }
    }
    return SCARA_OK;
}

static scara_status_t read_contact(ctx_t *c, const cJSON *root, scara_robot_t *r)
{
    static const char *const keys[] = {"model", "mu", "normal_force", "smoothing", NULL};
    static const char *const models[] = {"coulomb", "viscous", NULL};
    const cJSON *ct;
    unsigned model = 0;
    int has_eps = 0;
    r->contact = SCARA_CONTACT_NONE;
    TRY(get_object(c, root, "", "contact", 0, &ct));
    if (ct == NULL)
    {
        return SCARA_OK;
    }
    TRY(check_keys(c, ct, "contact", keys));
    TRY(get_choice(c, ct, "contact", "model", 0, models, "\"coulomb\" or \"viscous\"", &model));
    TRY(get_number(c, ct, "contact", "mu", NUM_GE0, 1, &r->mu, NULL));
    TRY(get_number(c, ct, "contact", "normal_force", NUM_GE0, 1, &r->fn, NULL));
    TRY(get_number(c, ct, "contact", "smoothing", NUM_GT0, 0, &r->eps_t, &has_eps));
    if (!has_eps)
    {
        r->eps_t = SCARA_R(0.001);
    }
    r->contact = model == 1 ? SCARA_CONTACT_VISCOUS : SCARA_CONTACT_COULOMB;
    return SCARA_OK;
}

/* A point or vector: 2 or 3 finite numbers; a 2-vector has z = 0; scara2r needs z = 0. */
static scara_status_t check_point(ctx_t *c, const cJSON *v, const char *path, scara_real_t out[3], int *count)
{
    char sub[FIELD_LEN];
    const cJSON *e;
    unsigned i = 0;
    int size;
    if (!cJSON_IsArray(v))
    {
        return fail(c, path, "must be an array of 2 or 3 numbers");
    }
    size = cJSON_GetArraySize(v);
    if (size != 2 && size != 3)
    {
        return fail(c, path, "must have 2 or 3 coordinates, has %d", size);
    }
    out[2] = SCARA_R(0.0);
    for (e = v->child; e != NULL; e = e->next, ++i)
    {
        double x = 0.0;
        path_index(sub, path, i);
        TRY(check_number(c, e, sub, NUM_ANY, &x));
        if (i == 2 && c->model == SCARA_MODEL_2R && x != 0.0)
        {
            return fail(c, sub, "must be 0 on a scara2r robot (planar)");
        }
        out[i] = (scara_real_t)x;
    }
    *count = size;
    return SCARA_OK;
}

static int same_point(const scara_real_t a[3], const scara_real_t b[3])
{
    return a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
}

static scara_status_t get_point(ctx_t *c, const cJSON *obj, const char *key, scara_real_t out[3], int *count)
{
    char path[FIELD_LEN];
    const cJSON *v = member(obj, key);
    path_key(path, "path", key);
    if (v == NULL)
    {
        return fail(c, path, "required");
    }
    return check_point(c, v, path, out, count);
}

static scara_status_t read_path_line(ctx_t *c, const cJSON *p, scara_path_t *path, int elbow)
{
    scara_real_t p0[3], p1[3], gamma_f = SCARA_R(0.0);
    double len;
    int n0 = 0, n1 = 0, has_gf = 0;
    TRY(get_point(c, p, "p0", p0, &n0));
    TRY(get_point(c, p, "p1", p1, &n1));
    if (n1 != n0)
    {
        return fail(c, "path.p1", "must have as many coordinates as p0 (%d)", n0);
    }
    if (same_point(p0, p1))
    {
        return fail(c, "path.p1", "must differ from p0");
    }
    TRY(get_number(c, p, "path", "gamma_f", NUM_ANY, 0, &gamma_f, &has_gf));
    len = sqrt((double)((p1[0] - p0[0]) * (p1[0] - p0[0]) + (p1[1] - p0[1]) * (p1[1] - p0[1]) +
                        (p1[2] - p0[2]) * (p1[2] - p0[2])));
    if (has_gf && !(fabs((double)gamma_f - len) <= 1e-9 * len))
    {
        return fail(c, "path.gamma_f", "must equal |p1 - p0| = %.17g (or be omitted)", len);
    }
    return scara_path_init_line(path, p0, p1, elbow);
}

static scara_status_t read_path_arc(ctx_t *c, const cJSON *p, scara_path_t *path, int elbow)
{
    scara_real_t centre[3], radius = 0, th0 = 0, th1 = 0;
    int n = 0;
    TRY(get_point(c, p, "center", centre, &n));
    TRY(get_number(c, p, "path", "radius", NUM_GT0, 1, &radius, NULL));
    TRY(get_number(c, p, "path", "theta0", NUM_ANY, 1, &th0, NULL));
    TRY(get_number(c, p, "path", "theta1", NUM_ANY, 1, &th1, NULL));
    if (th1 == th0)
    {
        return fail(c, "path.theta1", "must differ from theta0");
    }
    return scara_path_init_arc(path, centre, radius, th0, th1, elbow);
}

static scara_status_t read_path_spline(ctx_t *c, const cJSON *p, scara_path_t *path, int elbow)
{
    char sub[FIELD_LEN];
    scara_real_t pts[3 * SCARA_TASK_SPLINE_MAX_POINTS]; /* pts[3 i + axis], as lib/core takes */
    const cJSON *v = member(p, "points");
    const cJSON *e;
    unsigned i = 0;
    int size, first = 0;
    if (v == NULL)
    {
        return fail(c, "path.points", "required");
    }
    if (!cJSON_IsArray(v))
    {
        return fail(c, "path.points", "must be an array of points");
    }
    size = cJSON_GetArraySize(v);
    if (size < 3 || size > (int)SCARA_TASK_SPLINE_MAX_POINTS)
    {
        return fail(c, "path.points", "must have 3 to %u points, has %d", SCARA_TASK_SPLINE_MAX_POINTS, size);
    }
    for (e = v->child; e != NULL; e = e->next, ++i)
    {
        int count = 0;
        path_index(sub, "path.points", i);
        TRY(check_point(c, e, sub, &pts[3 * i], &count));
        if (i == 0)
        {
            first = count;
        }
        else if (count != first)
        {
            return fail(c, sub, "must have %d coordinates like points[0]", first);
        }
        if (i > 0 && same_point(&pts[3 * (i - 1)], &pts[3 * i]))
        {
            return fail(c, sub, "must differ from points[%u]", i - 1);
        }
    }
    return scara_path_init_spline(path, pts, (unsigned)size, elbow);
}

static scara_status_t read_path(ctx_t *c, const cJSON *root, scara_path_t *path)
{
    static const char *const types[] = {"spiral", "line", "arc", "spline", NULL};
    static const char *const keys_spiral[] = {"type", "gamma_f", "elbow", NULL};
    static const char *const keys_line[] = {"type", "p0", "p1", "gamma_f", "elbow", NULL};
    static const char *const keys_arc[] = {"type", "center", "radius", "theta0", "theta1", "elbow", NULL};
    static const char *const keys_spline[] = {"type", "points", "elbow", NULL};
    static const char *const *const keys[] = {keys_spiral, keys_line, keys_arc, keys_spline};
    static const char *const elbows[] = {"positive", "negative", NULL};
    const cJSON *p;
    unsigned type = 0, elbow = 0;
    scara_status_t st;

    TRY(get_object(c, root, "", "path", 1, &p));
    TRY(get_choice(c, p, "path", "type", 1, types, "\"spiral\", \"line\", \"arc\" or \"spline\"", &type));
    TRY(check_keys(c, p, "path", keys[type]));
    TRY(get_choice(c, p, "path", "elbow", 0, elbows, "\"positive\" or \"negative\"", &elbow));
    switch (type)
    {
    case 0:
    {
        scara_real_t gamma_f = 0;
        TRY(get_number(c, p, "path", "gamma_f", NUM_GT0, 1, &gamma_f, NULL));
        st = scara_path_init_spiral(path, gamma_f, elbow == 0 ? 1 : -1);
        break;
    }
    case 1:
        st = read_path_line(c, p, path, elbow == 0 ? 1 : -1);
        break;
    case 2:
        st = read_path_arc(c, p, path, elbow == 0 ? 1 : -1);
        break;
    default:
        st = read_path_spline(c, p, path, elbow == 0 ? 1 : -1);
        break;
    }
    /* SCARA_E_FORMAT comes from the checks above; anything else from lib/core, which should
     * never refuse what passed them. */
    if (st != SCARA_OK && st != SCARA_E_FORMAT)
    {
        fail(c, "path", "refused by the path setup: %s", scara_status_str(st));
    }
    return st;
}

static scara_status_t read_planner(ctx_t *c, const cJSON *root, scara_plan_settings_t *o)
{
    static const char *const keys[] = {"method",  "grid",       "table_dt",   "degree", "min_power",
                                       "tf_init", "u_headroom", "i_headroom", NULL};
    static const char *const methods[] = {"auto", "thesis", NULL};
    const cJSON *pl;
    unsigned method = 0;
    int has_degree = 0, has_min_power = 0, present = 0;

    scara_plan_settings_default(o);
    TRY(get_object(c, root, "", "planner", 0, &pl));
    if (pl == NULL)
    {
        return SCARA_OK;
    }
    TRY(check_keys(c, pl, "planner", keys));
    TRY(get_choice(c, pl, "planner", "method", 0, methods, "\"auto\" or \"thesis\"", &method));
    o->method = method == 1 ? SCARA_METHOD_THESIS : SCARA_METHOD_AUTO;
    TRY(get_integer(c, pl, "planner", "grid", 10, 200000, &o->grid, &present));
    TRY(get_number(c, pl, "planner", "table_dt", NUM_GT0, 0, &o->table_dt, NULL));
    if (!(o->table_dt <= SCARA_R(0.1)))
    {
        return fail(c, "planner.table_dt", "must be <= 0.1");
    }
    TRY(get_integer(c, pl, "planner", "degree", 5, 20, &o->degree, &has_degree));
    TRY(get_integer(c, pl, "planner", "min_power", 4, 5, &o->min_power, &has_min_power));
    /* At least one free coefficient per polynomial after the 4 end conditions. */
    if (!(o->min_power + 3 < o->degree))
    {
        if (has_min_power)
        {
            return fail(c, "planner.min_power", "must be < degree - 3 (degree %u)", o->degree);
        }
        return fail(c, "planner.degree", "must be > min_power + 3 (min_power %u)", o->min_power);
    }
    TRY(get_number(c, pl, "planner", "tf_init", NUM_GT0, 0, &o->tf_init, NULL));
    /* the share of U_max and I_max left to the drive's loop */
    TRY(get_number(c, pl, "planner", "u_headroom", NUM_GE0, 0, &o->u_headroom, NULL));
    if (!(o->u_headroom < 0.5))
    {
        return fail(c, "planner.u_headroom", "must be < 0.5");
    }
    TRY(get_number(c, pl, "planner", "i_headroom", NUM_GE0, 0, &o->i_headroom, NULL));
    if (!(o->i_headroom < 0.5))
    {
        return fail(c, "planner.i_headroom", "must be < 0.5");
    }
    return SCARA_OK;
}

static scara_status_t read_name(ctx_t *c, const cJSON *root, char name[SCARA_TASK_NAME_MAX + 1])
{
    const cJSON *v = member(root, "name");
    const unsigned char *s;
    size_t len;
    if (v == NULL)
    {
        return fail(c, "name", "required");
    }
    if (!cJSON_IsString(v))
    {
        return fail(c, "name", "must be a string");
    }
    len = strlen(v->valuestring);
    if (len == 0)
    {
        return fail(c, "name", "must not be empty");
    }
    if (len > SCARA_TASK_NAME_MAX)
    {
        return fail(c, "name", "longer than %d bytes (UTF-8): %zu", SCARA_TASK_NAME_MAX, len);
    }
    for (s = (const unsigned char *)v->valuestring; *s != '\0'; ++s)
    {
        if (*s < 0x20 || *s == 0x7F)
        {
            return fail(c, "name", "must not contain control characters");
        }
    }
    memcpy(name, v->valuestring, len + 1);
    return SCARA_OK;
}

static scara_status_t read_task(ctx_t *c, const cJSON *root, scara_task_t *t)
{
    static const char *const keys[] = {"format", "name",    "robot",   "motors", "limits",
                                       "path",   "contact", "planner", NULL};
    const cJSON *format;
    robot_extra_t extra;
    memset(&extra, 0, sizeof extra);

    TRY(check_keys(c, root, "", keys));
    format = member(root, "format");
    if (format == NULL)
    {
        return fail(c, "format", "required");
    }
    if (!cJSON_IsString(format))
    {
        return fail(c, "format", "must be the string \"scara-task/1\"");
    }
    if (strcmp(format->valuestring, "scara-task/1") != 0)
    {
        return fail(c, "format", "unsupported format (this reader knows \"scara-task/1\")");
    }
    TRY(read_name(c, root, t->name));
    TRY(read_robot(c, root, &t->problem.robot, &extra));
    scara_limits_clear(&t->problem.limits);
    TRY(read_motors(c, root, t));
    if (extra.has_links)
    {
        scara_real_t gears[SCARA_MAX_JOINTS];
        unsigned i;
        scara_status_t st;
        for (i = 0; i < c->n; ++i)
        {
            gears[i] = t->problem.motors[i].gear;
        }
        st = scara_robot_from_links(&t->problem.robot, extra.links,
                                    extra.has_rotor_inertia ? extra.rotor_inertia : NULL, gears);
        if (st != SCARA_OK)
        {
            fail(c, "robot.links", "refused by scara_robot_from_links: %s", scara_status_str(st));
            return st;
        }
    }
    TRY(read_limits(c, root, &t->problem.limits));
    TRY(read_contact(c, root, &t->problem.robot));
    TRY(read_path(c, root, &t->problem.path));
    return read_planner(c, root, &t->problem.settings);
}

/* ------------------------------------------------------------------------------------ */
/* Entry points                                                                         */

scara_status_t scara_task_parse(const char *json_text, size_t len, scara_task_t *task,
                                scara_task_error_t *err)
{
    scara_task_error_t local;
    ctx_t c;
    cJSON *root;
    const char *end = NULL;
    scara_status_t st;

    if (err == NULL)
    {
        err = &local;
    }
    memset(err, 0, sizeof *err);
    if (task == NULL || json_text == NULL)
    {
        set_error(err, "$", "invalid argument (NULL)");
        if (task != NULL)
        {
            memset(task, 0, sizeof *task);
        }
        return SCARA_E_ARG;
    }
    memset(task, 0, sizeof *task);
    if (!json_strict_check(json_text, len, err))
    {
        return SCARA_E_FORMAT;
    }
    /* The scan passed, so cJSON can only fail for lack of memory. The end pointer (not the
     * global cJSON_GetErrorPtr) keeps this thread-safe. */
    root = cJSON_ParseWithLengthOpts(json_text, len, &end, 0);
    if (root == NULL)
    {
        unsigned long line = 0, col = 0;
        size_t pos = end != NULL && end >= json_text && (size_t)(end - json_text) <= len
                         ? (size_t)(end - json_text)
                         : 0;
        text_position((const unsigned char *)json_text, pos, &line, &col);
        set_error(err, "$", "cJSON failed at line %lu, column %lu (out of memory?)", line, col);
        return SCARA_E_INTERNAL;
    }
    c.err = err;
    c.model = SCARA_MODEL_2R;
    c.n = 2;
    if (!cJSON_IsObject(root))
    {
        st = fail(&c, "$", "the top level must be a JSON object");
    }
    else
    {
        st = find_duplicate(&c, root, "");
        if (st == SCARA_OK)
        {
            st = read_task(&c, root, task);
        }
    }
    cJSON_Delete(root);
    if (st != SCARA_OK)
    {
        memset(task, 0, sizeof *task);
    }
    return st;
}

scara_status_t scara_task_load_file(const char *file, scara_task_t *task, scara_task_error_t *err)
{
    scara_task_error_t local;
    FILE *fp;
    char *buf = NULL;
    size_t len = 0, cap = 0;
    scara_status_t st;

    if (err == NULL)
    {
        err = &local;
    }
    memset(err, 0, sizeof *err);
    if (task != NULL)
    {
        memset(task, 0, sizeof *task);
    }
    if (file == NULL || task == NULL)
    {
        set_error(err, "$", "invalid argument (NULL)");
        return SCARA_E_ARG;
    }
    errno = 0;
    fp = fopen(file, "rb");
    if (fp == NULL)
    {
        set_error(err, "$", "cannot open: %s", strerror(errno));
        return SCARA_E_IO;
    }
    /* Read in growing chunks: works for pipes and files whose size is not known. */
    for (;;)
    {
        size_t got;
        if (len == cap)
        {
            char *grown;
            if (cap > SCARA_TASK_FILE_MAX)
            {
                free(buf);
                fclose(fp);
                set_error(err, "$", "file larger than %u bytes", SCARA_TASK_FILE_MAX);
                return SCARA_E_FORMAT;
            }
            cap = cap == 0 ? 4096 : cap * 2;
            grown = realloc(buf, cap + 1);
            if (grown == NULL)
            {
                free(buf);
                fclose(fp);
                set_error(err, "$", "out of memory");
                return SCARA_E_INTERNAL;
            }
            buf = grown;
        }
        got = fread(buf + len, 1, cap - len, fp);
        len += got;
        if (got == 0 || len < cap)
        {
            if (ferror(fp))
            {
                int e = errno;
                free(buf);
                fclose(fp);
                set_error(err, "$", "cannot read: %s", strerror(e != 0 ? e : EIO));
                return SCARA_E_IO;
            }
            if (feof(fp))
            {
                break;
            }
        }
    }
    fclose(fp);
    if (len > SCARA_TASK_FILE_MAX)
    {
        free(buf);
        set_error(err, "$", "file larger than %u bytes", SCARA_TASK_FILE_MAX);
        return SCARA_E_FORMAT;
    }
    st = scara_task_parse(buf, len, task, err);
    free(buf);
    return st;
}

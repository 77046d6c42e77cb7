/* The release and build identity (scara_version.h). */
#include <stdio.h>
#include <string.h>

#include "scara_version.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

static int is_lower_hex(char c)
{
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
}

static void test_version_str_ShouldBeTheReleasePlusSixteenHexDigitsOfTheBuild(void)
{
    const char *v = scara_version_str();
    const size_t n = strlen(SCARA_VERSION);
    TEST_ASSERT_NOT_NULL(v);
    TEST_ASSERT_EQUAL_INT(0, strncmp(v, SCARA_VERSION, n));
    TEST_ASSERT_EQUAL_INT('+', v[n]);
    /* built by the Makefile: the identity is there, not "unknown" */
    TEST_ASSERT_EQUAL_UINT64(n + 1u + 16u, strlen(v));
    for (size_t k = n + 1u; v[k] != '\0'; ++k)
    {
        TEST_ASSERT_TRUE(is_lower_hex(v[k]));
    }
    TEST_ASSERT_EQUAL_PTR(v, scara_version_str()); /* one constant */
}

static void test_version_macros_ShouldSpellTheReleaseString(void)
{
    char buf[32];
    (void)snprintf(buf, sizeof buf, "%d.%d.%d", SCARA_VERSION_MAJOR, SCARA_VERSION_MINOR,
                   SCARA_VERSION_PATCH);
    TEST_ASSERT_EQUAL_STRING(SCARA_VERSION, buf);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_version_str_ShouldBeTheReleasePlusSixteenHexDigitsOfTheBuild);
    RUN_TEST(test_version_macros_ShouldSpellTheReleaseString);
    return UNITY_END();
}

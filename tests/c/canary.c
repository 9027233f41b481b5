/* Negative controls for the memory-checking tests: each mode commits one deliberate error that
 * AddressSanitizer/UBSan (tests/test_sanitizers.py) or valgrind (tests/test_valgrind.py) must
 * report, so that a silently disabled checker cannot pass the real tests.
 *
 *     canary overflow | leak | ub | uninit | clean
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int main(int argc, char **argv) {
    const char *mode = argc > 1 ? argv[1] : "clean";
    volatile int n = argc + 7; /* values the compiler cannot fold */
    if (strcmp(mode, "overflow") == 0) {
        int *a = malloc(8 * sizeof *a);
        a[n] = 1; /* one past the end */
        printf("%d\n", a[0]);
        free(a);
    } else if (strcmp(mode, "leak") == 0) {
        void *p = malloc(123);
        printf("%p\n", p);
        p = NULL;
    } else if (strcmp(mode, "ub") == 0) {
        int big = 2147483647 - 8 + n; /* signed overflow */
        printf("%d\n", big);
    } else if (strcmp(mode, "uninit") == 0) {
        int *a = malloc(4 * sizeof *a);
        if (a[n % 4] > 0) printf("positive\n"); /* a conditional jump on uninitialised memory */
        free(a);
    }
    return 0;
}

/* Helpers the model units share (unit_support.h). */
#include "unit_support.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int unit_fail(char *msg, size_t msg_len, const char *fmt, ...)
{
    va_list ap;
    if (msg != NULL && msg_len > 0) {
        va_start(ap, fmt);
        vsnprintf(msg, msg_len, fmt, ap);
        va_end(ap);
    }
    return 1;
}

void *unit_allocate(const ModelAllocator *alloc, size_t size, const char *what, char *msg, size_t msg_len)
{
    void *m;
    if (alloc == NULL || alloc->calloc_fn == NULL || alloc->free_fn == NULL) {
        unit_fail(msg, msg_len, "no memory functions were given");
        return NULL;
    }
    m = alloc->calloc_fn(1, size);
    if (m == NULL) {
        unit_fail(msg, msg_len, "out of memory allocating the %s", what);
        return NULL;
    }
    memcpy(m, alloc, sizeof *alloc);
    return m;
}

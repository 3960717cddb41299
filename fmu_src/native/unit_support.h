/* Helpers the model units share: the one-sentence problem message and the allocation of a
 * unit's Model with a copy of the importer's memory functions. */
#ifndef GEARMODEL_UNIT_SUPPORT_H
#define GEARMODEL_UNIT_SUPPORT_H

#include <stddef.h>

#include "model.h"

/* Write one sentence into msg (at most msg_len bytes, always terminated); return 1. */
#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
int unit_fail(char *msg, size_t msg_len, const char *fmt, ...);

/* A zeroed block of `size` bytes whose first member is a ModelAllocator, set to a copy of
 * *alloc (the glue's struct need not outlive model_new); NULL with the reason in msg. */
void *unit_allocate(const ModelAllocator *alloc, size_t size, const char *what, char *msg, size_t msg_len);

#endif

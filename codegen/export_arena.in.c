/* @name@: the static arena DAQP allocates from (see daqp/rmpc_memory.h). */
#include <stddef.h>

#include "daqp/rmpc_names.h"
#include "daqp/types.h"

#define A8(bytes) ((((bytes) + 7u) / 8u) * 8u)
#define F sizeof(c_float)
#define I sizeof(int)
/* n variables, m constraints of which n are simple bounds */
#define NEED(n, m) (A8(sizeof(DAQPSettings)) + 5u * A8(((n) + 1u) * F) + A8(((n) + 1u) * I) \
  + A8(((n) + 1u) * ((n) + 2u) / 2u * F) + 3u * A8((n) * F) + 3u * A8((m) * F) + A8((n) * ((m) - (n)) * F) \
  + A8((m) * I) + A8(((n) + 1u) * (n) / 2u * F))
#define ARENA_BYTES (@need@)

static double arena[ARENA_BYTES / sizeof(double) + 1];
static size_t used = 0;

void* @name@_arena_malloc(size_t bytes) {
  size_t start = used;
  if (A8(bytes) > ARENA_BYTES - used) return NULL;  /* never reached: the sizes are DAQP's */
  used += A8(bytes);
  return (char*)arena + start;
}

void @name@_arena_free(void* block) { (void)block; }  /* the workspaces live for the program */

unsigned long @name@_arena_used(void) { return (unsigned long)used; }

unsigned long @name@_arena_bytes(void) { return (unsigned long)ARENA_BYTES; }

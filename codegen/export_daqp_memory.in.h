/* @name@: DAQP's allocations come from @name@'s static arena (@name@_arena.c), sized
 * exactly for its setup; nothing is ever taken from the heap. Included after DAQP's own includes. */
#ifndef @N@_DAQP_MEMORY_H
#define @N@_DAQP_MEMORY_H
#include <stddef.h>
void* @name@_arena_malloc(size_t bytes);
void @name@_arena_free(void* block);
#define malloc(bytes) @name@_arena_malloc(bytes)
#define free(block) @name@_arena_free(block)
#endif

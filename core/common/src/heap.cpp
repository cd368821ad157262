#include "relicscan/common/heap.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

namespace relicscan {

void tuneHeapForLargeBuffers(size_t reserveBytes)
{
	/* One arena: threads' allocations (image encoders, file writers) come from the same
	 * huge-page heap instead of per-thread arenas of 4 KiB pages, each first touch of which
	 * costs a fault (about 3.5 ms per MiB measured on the 2-core VM, 0.07 ms with huge pages). */
	mallopt(M_ARENA_MAX, 1);
	mallopt(M_MMAP_THRESHOLD, static_cast<int>(std::min<size_t>(reserveBytes + (64u << 20), 0x7fffffff)));
	mallopt(M_TRIM_THRESHOLD, static_cast<int>(std::min<size_t>(reserveBytes * 2, 0x7fffffff)));
	mallopt(M_TOP_PAD, 64 * 1024 * 1024);
	/* Grow the heap (virtual memory only: nothing is touched), advise huge pages over it, and
	 * give it back to malloc, which keeps it. */
	void *p = std::malloc(reserveBytes);
	if (!p)
		return;
	const uintptr_t huge = 2u << 20;
	const uintptr_t begin = (reinterpret_cast<uintptr_t>(p) + huge - 1) & ~(huge - 1);
	const uintptr_t end = (reinterpret_cast<uintptr_t>(p) + reserveBytes) & ~(huge - 1);
	if (end > begin)
		madvise(reinterpret_cast<void *>(begin), end - begin, MADV_HUGEPAGE);
	std::free(p);
}

} // namespace relicscan

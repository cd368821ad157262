#pragma once

#include <cstddef>

namespace relicscan {

/* Large buffers (a cloud, its developed coordinates, the images) are first touched a page at a
 * time, and on small boards and VMs each page fault is dear. This keeps big allocations on the
 * heap (no mmap per buffer), in one arena for all threads, keeps freed memory for reuse, and asks the kernel for transparent
 * huge pages over a reserved stretch of the heap. Call once at the start of main(). Harmless
 * where huge pages are off. */
void tuneHeapForLargeBuffers(size_t reserveBytes = size_t(384) << 20);

} // namespace relicscan

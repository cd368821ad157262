#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

namespace relicscan::drivers::test {

/*
 * A user-space fake of the GPIO character device as libgpiod 1.6 drives it (uAPI v1): chips at
 * /dev/<name> (open, lstat/stat, the sysfs dev attribute, scandir of /dev), GET_CHIPINFO,
 * GET_LINEINFO, GET_LINEHANDLE, GET_LINEEVENT, GPIOHANDLE_GET/SET_LINE_VALUES, and edge events
 * read from the event fd (a pipe: the real ppoll and read work on it) with CLOCK_MONOTONIC
 * timestamps. It fails where the kernel does: EBUSY for a requested or kernel-held line, EINVAL
 * for offsets beyond the chip or contradictory flags, EPERM for setting an input.
 *
 * Levels are physical; a request's active-low flag turns them into the logical values the
 * caller sees, as the kernel does. The world outside (a turntable's switch, a button) is the
 * test's: onOutput() sees every output change, driveInput() moves an input.
 */
class FakeGpioUapi
{
public:
	static FakeGpioUapi &instance();

	/* Removes every chip (their fds stay valid: they answer ENODEV). */
	void reset();
	/* A chip at /dev/<name>, "254:<minor>" in sysfs. Returns its index. */
	int addChip(const std::string &name, const std::string &label, unsigned lines);
	/* A line the kernel holds (a driver's): requesting it is EBUSY. */
	void holdLine(int chip, unsigned offset, const std::string &consumer);

	/* Physical level of a line; sets an input and queues its edge event (if requested). As in
	 * the kernel, a request queues at most 16 events: while 16 are unread, new ones are dropped
	 * (the level still changes). */
	int level(int chip, unsigned offset);
	void driveInput(int chip, unsigned offset, int physical, int64_t timestampNs);
	/* Events of a line dropped because its queue was full. */
	uint64_t eventsDropped(int chip, unsigned offset);

	/* Called (without the fake's lock) after an output line changed physically. */
	std::function<void(int chip, unsigned offset, int physical, int64_t timeNs)> onOutput;
	/* Nanoseconds the caller of a SET_LINE_VALUES stalls before the level changes (a preempted
	 * stepping thread): 0 for none. */
	std::function<int64_t(int chip, unsigned offset, int physical)> delayBeforeSet;

	/* Rising edges of an output, in CLOCK_MONOTONIC ns (room for 1 << 20 kept in advance). */
	std::vector<int64_t> risingEdges(int chip, unsigned offset);
	/* Requests made and released, per chip. */
	int openFds() const;

	/* Allocations made by thread tid while it is outside the fake (0: count nothing). */
	void watchAllocations(int tid);
	uint64_t allocations() const { return allocations_.load(); }
	/* Records the blocks malloc or calloc returned to code in [codeBegin, codeBegin + length)
	 * (a library's text: libgpiod's), from any thread, up to 256; length 0 stops. */
	void recordAllocationsFrom(const void *codeBegin, size_t length);
	std::vector<std::pair<uintptr_t, size_t>> recordedAllocations() const;

	// The shim's entry points.
	bool open(const char *path, int &ret);
	bool close(int fd, int &ret);
	bool ioctl(int fd, unsigned long request, void *arg, int &ret);
	bool stat(const char *path, void *st, int &ret);
	bool access(const char *path, int &ret);
	bool scandir(const char *dir, void *names, int (*filter)(const void *), int &ret);
	void countAlloc();
	void noteAlloc(void *p, size_t n, void *caller);

private:
	struct Line;
	struct Chip;
	struct Fd;
	FakeGpioUapi();
	Chip *chipOfPath(const char *path, bool sysfs);
	void emitLocked(Line &line, int64_t ts);

	mutable std::mutex mutex_;
	std::vector<Chip *> chips_;
	std::vector<Chip *> retired_; // removed by reset(), kept for the fds still open on them
	std::vector<Fd *> fds_; // by fd number
	std::atomic<int> watched_{0};
	std::atomic<uint64_t> allocations_{0};
	std::atomic<bool> active_{false};
	std::atomic<uintptr_t> recordBegin_{0}, recordEnd_{0};
	std::atomic<size_t> recorded_{0};
	std::pair<uintptr_t, size_t> records_[256] = {}; // filled without allocating
};

} // namespace relicscan::drivers::test

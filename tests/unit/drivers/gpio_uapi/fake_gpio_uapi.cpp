#include "fake_gpio_uapi.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <dirent.h>
#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <linux/gpio.h>

namespace relicscan::drivers::test {

namespace {

constexpr size_t kMaxFd = 4096;
constexpr size_t kEventQueue = 16; // the kernel's per-request event FIFO
std::atomic<FakeGpioUapi *> gInstance{nullptr}; // constant-initialised: safe before main
thread_local int tInFake = 0; // in the executable: initial-exec TLS, no allocation

struct InFake {
	InFake() { ++tInFake; }
	~InFake() { --tInFake; }
};

int64_t nowNs()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int rawOpen(const char *path, int flags)
{
	return int(syscall(SYS_openat, AT_FDCWD, path, flags, 0));
}

bool fail(int err, int &ret)
{
	errno = err;
	ret = -1;
	return true;
}

void copyName(char *dst, size_t n, const std::string &s)
{
	std::memset(dst, 0, n);
	std::strncpy(dst, s.c_str(), n - 1);
}

} // namespace

struct FakeGpioUapi::Line {
	std::string name;
	std::string consumer;
	bool kernelHeld = false;
	bool requested = false;
	bool output = false;
	bool activeLow = false;
	uint32_t handleFlags = 0;
	uint32_t eventFlags = 0;
	int physical = 0;
	int eventWriteFd = -1;
	uint64_t eventsDropped = 0; // by the full queue
	std::vector<int64_t> rising;
};

struct FakeGpioUapi::Chip {
	std::string name;
	std::string label;
	int minor = 0;
	std::vector<Line> lines;
	bool removed = false;
};

struct FakeGpioUapi::Fd {
	enum Kind { ChipFd, HandleFd, EventFd } kind = ChipFd;
	Chip *chip = nullptr;
	std::vector<unsigned> offsets;
	int writeFd = -1;
};

FakeGpioUapi::FakeGpioUapi() : fds_(kMaxFd, nullptr) {}

FakeGpioUapi &FakeGpioUapi::instance()
{
	static FakeGpioUapi *f = [] {
		auto *p = new FakeGpioUapi; // never destroyed: the shim may call it at exit
		gInstance = p;
		return p;
	}();
	return *f;
}

void FakeGpioUapi::reset()
{
	std::lock_guard lock(mutex_);
	for (Chip *c : chips_) {
		c->removed = true; // kept: fds still point at it
		retired_.push_back(c);
	}
	chips_.erase(std::remove_if(chips_.begin(), chips_.end(), [](Chip *c) { return c->removed; }), chips_.end());
	onOutput = nullptr;
	delayBeforeSet = nullptr;
	active_ = false;
}

int FakeGpioUapi::addChip(const std::string &name, const std::string &label, unsigned lines)
{
	std::lock_guard lock(mutex_);
	auto *c = new Chip;
	c->name = name;
	c->label = label;
	c->minor = int(chips_.size());
	c->lines.resize(lines);
	for (unsigned i = 0; i < lines; ++i)
		c->lines[i].name = "GPIO" + std::to_string(i);
	chips_.push_back(c);
	active_ = true;
	return int(chips_.size()) - 1;
}

void FakeGpioUapi::holdLine(int chip, unsigned offset, const std::string &consumer)
{
	std::lock_guard lock(mutex_);
	Line &l = chips_.at(size_t(chip))->lines.at(offset);
	l.kernelHeld = true;
	l.consumer = consumer;
}

int FakeGpioUapi::level(int chip, unsigned offset)
{
	std::lock_guard lock(mutex_);
	return chips_.at(size_t(chip))->lines.at(offset).physical;
}

void FakeGpioUapi::emitLocked(Line &l, int64_t ts)
{
	if (!l.requested || l.eventWriteFd < 0)
		return;
	const int logical = l.physical ^ int(l.activeLow);
	const uint32_t want = logical ? GPIOEVENT_REQUEST_RISING_EDGE : GPIOEVENT_REQUEST_FALLING_EDGE;
	if (!(l.eventFlags & want))
		return;
	/* The kernel keeps 16 events per line request (uAPI v1: a kfifo of 16 gpioevent_data) and
	 * drops the new ones while it is full ("event FIFO is full - event dropped"). The pipe's
	 * count, asked by the raw system call (the shim's ioctl would come back here). */
	int queued = 0;
	if (::syscall(SYS_ioctl, l.eventWriteFd, FIONREAD, &queued) == 0 &&
	    size_t(queued) >= kEventQueue * sizeof(gpioevent_data)) {
		++l.eventsDropped;
		return;
	}
	gpioevent_data e{};
	e.timestamp = uint64_t(ts);
	e.id = logical ? GPIOEVENT_EVENT_RISING_EDGE : GPIOEVENT_EVENT_FALLING_EDGE;
	(void)!::write(l.eventWriteFd, &e, sizeof(e));
}

void FakeGpioUapi::driveInput(int chip, unsigned offset, int physical, int64_t timestampNs)
{
	InFake in;
	std::lock_guard lock(mutex_);
	Line &l = chips_.at(size_t(chip))->lines.at(offset);
	if (l.requested && l.output)
		return; // an output is driven by its owner
	if (l.physical == physical)
		return;
	l.physical = physical;
	emitLocked(l, timestampNs);
}

uint64_t FakeGpioUapi::eventsDropped(int chip, unsigned offset)
{
	std::lock_guard lock(mutex_);
	return chips_.at(size_t(chip))->lines.at(offset).eventsDropped;
}

std::vector<int64_t> FakeGpioUapi::risingEdges(int chip, unsigned offset)
{
	std::lock_guard lock(mutex_);
	return chips_.at(size_t(chip))->lines.at(offset).rising;
}

int FakeGpioUapi::openFds() const
{
	std::lock_guard lock(mutex_);
	return int(std::count_if(fds_.begin(), fds_.end(), [](Fd *f) { return f != nullptr; }));
}

void FakeGpioUapi::watchAllocations(int tid)
{
	allocations_ = 0;
	watched_ = tid;
}

void FakeGpioUapi::recordAllocationsFrom(const void *codeBegin, size_t length)
{
	recordEnd_ = 0;
	if (!length)
		return; // stopped: what was recorded stays
	recorded_ = 0;
	recordBegin_ = uintptr_t(codeBegin);
	recordEnd_ = uintptr_t(codeBegin) + length;
}

std::vector<std::pair<uintptr_t, size_t>> FakeGpioUapi::recordedAllocations() const
{
	const size_t n = std::min<size_t>(recorded_.load(), 256);
	return std::vector<std::pair<uintptr_t, size_t>>(records_, records_ + n);
}

void FakeGpioUapi::noteAlloc(void *p, size_t n, void *caller)
{
	const auto c = uintptr_t(caller);
	const uintptr_t end = recordEnd_.load(std::memory_order_relaxed);
	if (!p || !end || c < recordBegin_.load(std::memory_order_relaxed) || c >= end)
		return;
	const size_t i = recorded_++;
	if (i < 256)
		records_[i] = {uintptr_t(p), n};
}

void FakeGpioUapi::countAlloc()
{
	const int w = watched_.load(std::memory_order_relaxed);
	if (!w || tInFake)
		return;
	if (int(syscall(SYS_gettid)) == w)
		allocations_.fetch_add(1, std::memory_order_relaxed);
}

FakeGpioUapi::Chip *FakeGpioUapi::chipOfPath(const char *path, bool sysfs)
{
	if (!path)
		return nullptr;
	const char *prefix = sysfs ? "/sys/bus/gpio/devices/" : "/dev/";
	const size_t n = std::strlen(prefix);
	if (std::strncmp(path, prefix, n) != 0)
		return nullptr;
	const char *name = path + n;
	for (Chip *c : chips_) {
		const size_t len = c->name.size();
		if (std::strncmp(name, c->name.c_str(), len) != 0)
			continue;
		if (!sysfs && name[len] == 0)
			return c;
		if (sysfs && std::strcmp(name + len, "/dev") == 0)
			return c;
	}
	return nullptr;
}

bool FakeGpioUapi::open(const char *path, int &ret)
{
	if (!active_.load())
		return false;
	InFake in;
	std::lock_guard lock(mutex_);
	if (Chip *c = chipOfPath(path, false)) {
		const int fd = rawOpen("/dev/null", O_RDWR | O_CLOEXEC);
		if (fd < 0 || size_t(fd) >= kMaxFd)
			return fail(EMFILE, ret);
		fds_[size_t(fd)] = new Fd{Fd::ChipFd, c, {}, -1};
		ret = fd;
		return true;
	}
	if (Chip *c = chipOfPath(path, true)) {
		/* The sysfs dev attribute libgpiod compares with the node's major:minor. */
		const int fd = int(memfd_create("gpio-dev", MFD_CLOEXEC));
		const std::string dev = "254:" + std::to_string(c->minor) + "\n";
		(void)!::write(fd, dev.data(), dev.size());
		lseek(fd, 0, SEEK_SET);
		ret = fd;
		return true;
	}
	return false;
}

bool FakeGpioUapi::close(int fd, int &ret)
{
	if (fd < 0 || size_t(fd) >= kMaxFd)
		return false;
	Fd *f;
	{
		std::lock_guard lock(mutex_);
		f = fds_[size_t(fd)];
		if (!f)
			return false;
		fds_[size_t(fd)] = nullptr;
		if (f->kind != Fd::ChipFd)
			for (unsigned o : f->offsets) {
				Line &l = f->chip->lines[o];
				l.requested = false;
				l.consumer.clear();
				l.eventWriteFd = -1;
			}
	}
	if (f->writeFd >= 0)
		syscall(SYS_close, f->writeFd);
	delete f;
	ret = int(syscall(SYS_close, fd));
	return true;
}

bool FakeGpioUapi::stat(const char *path, void *out, int &ret)
{
	if (!active_.load())
		return false;
	std::lock_guard lock(mutex_);
	Chip *c = chipOfPath(path, false);
	if (!c)
		return false;
	auto *st = static_cast<struct stat *>(out);
	std::memset(st, 0, sizeof(*st));
	st->st_mode = S_IFCHR | 0660;
	st->st_rdev = makedev(254, unsigned(c->minor));
	ret = 0;
	return true;
}

bool FakeGpioUapi::access(const char *path, int &ret)
{
	if (!active_.load())
		return false;
	std::lock_guard lock(mutex_);
	if (!chipOfPath(path, true))
		return false;
	ret = 0;
	return true;
}

bool FakeGpioUapi::scandir(const char *dir, void *namesOut, int (*filter)(const void *), int &ret)
{
	if (!active_.load() || !dir || std::strcmp(dir, "/dev") != 0)
		return false;
	std::vector<std::string> names;
	{
		std::lock_guard lock(mutex_);
		for (Chip *c : chips_)
			names.push_back(c->name);
	}
	std::sort(names.begin(), names.end());
	auto **list = static_cast<dirent **>(std::malloc(sizeof(dirent *) * (names.size() + 1)));
	int n = 0;
	for (const auto &name : names) {
		auto *d = static_cast<dirent *>(std::calloc(1, sizeof(dirent)));
		d->d_type = DT_CHR;
		copyName(d->d_name, sizeof(d->d_name), name);
		if (filter && !filter(d)) {
			std::free(d);
			continue;
		}
		list[n++] = d;
	}
	*static_cast<dirent ***>(namesOut) = list;
	ret = n;
	return true;
}

bool FakeGpioUapi::ioctl(int fd, unsigned long request, void *arg, int &ret)
{
	if (fd < 0 || size_t(fd) >= kMaxFd)
		return false;
	InFake in;
	std::unique_lock lock(mutex_);
	Fd *f = fds_[size_t(fd)];
	if (!f)
		return false;
	Chip *c = f->chip;
	if (c->removed)
		return fail(ENODEV, ret);
	ret = 0;
	const unsigned n = unsigned(c->lines.size());

	if (f->kind == Fd::ChipFd) {
		switch (request) {
		case GPIO_GET_CHIPINFO_IOCTL: {
			auto *info = static_cast<gpiochip_info *>(arg);
			copyName(info->name, sizeof(info->name), c->name);
			copyName(info->label, sizeof(info->label), c->label);
			info->lines = n;
			return true;
		}
		case GPIO_GET_LINEINFO_IOCTL: {
			auto *info = static_cast<gpioline_info *>(arg);
			if (info->line_offset >= n)
				return fail(EINVAL, ret);
			const Line &l = c->lines[info->line_offset];
			info->flags = 0;
			if (l.requested || l.kernelHeld)
				info->flags |= GPIOLINE_FLAG_KERNEL;
			if (l.output)
				info->flags |= GPIOLINE_FLAG_IS_OUT;
			if (l.activeLow)
				info->flags |= GPIOLINE_FLAG_ACTIVE_LOW;
			if (l.handleFlags & GPIOHANDLE_REQUEST_BIAS_PULL_UP)
				info->flags |= GPIOLINE_FLAG_BIAS_PULL_UP;
			if (l.handleFlags & GPIOHANDLE_REQUEST_BIAS_PULL_DOWN)
				info->flags |= GPIOLINE_FLAG_BIAS_PULL_DOWN;
			copyName(info->name, sizeof(info->name), l.name);
			copyName(info->consumer, sizeof(info->consumer), l.consumer);
			return true;
		}
		case GPIO_GET_LINEHANDLE_IOCTL: {
			auto *req = static_cast<gpiohandle_request *>(arg);
			const uint32_t fl = req->flags;
			if (req->lines == 0 || req->lines > GPIOHANDLES_MAX)
				return fail(EINVAL, ret);
			if ((fl & GPIOHANDLE_REQUEST_INPUT) && (fl & GPIOHANDLE_REQUEST_OUTPUT))
				return fail(EINVAL, ret);
			if ((fl & (GPIOHANDLE_REQUEST_OPEN_DRAIN | GPIOHANDLE_REQUEST_OPEN_SOURCE)) &&
			    !(fl & GPIOHANDLE_REQUEST_OUTPUT))
				return fail(EINVAL, ret);
			for (uint32_t i = 0; i < req->lines; ++i) {
				if (req->lineoffsets[i] >= n)
					return fail(EINVAL, ret);
				const Line &l = c->lines[req->lineoffsets[i]];
				if (l.requested || l.kernelHeld)
					return fail(EBUSY, ret);
			}
			const int hfd = rawOpen("/dev/null", O_RDWR | O_CLOEXEC);
			if (hfd < 0 || size_t(hfd) >= kMaxFd)
				return fail(EMFILE, ret);
			auto *h = new Fd{Fd::HandleFd, c, {}, -1};
			for (uint32_t i = 0; i < req->lines; ++i) {
				Line &l = c->lines[req->lineoffsets[i]];
				l.requested = true;
				l.output = fl & GPIOHANDLE_REQUEST_OUTPUT;
				l.activeLow = fl & GPIOHANDLE_REQUEST_ACTIVE_LOW;
				l.handleFlags = fl;
				l.consumer = req->consumer_label;
				if (l.output) {
					l.rising.reserve(1 << 20);
					l.physical = (req->default_values[i] ? 1 : 0) ^ int(l.activeLow);
				}
				h->offsets.push_back(req->lineoffsets[i]);
			}
			fds_[size_t(hfd)] = h;
			req->fd = hfd;
			return true;
		}
		case GPIO_GET_LINEEVENT_IOCTL: {
			auto *req = static_cast<gpioevent_request *>(arg);
			if (req->lineoffset >= n)
				return fail(EINVAL, ret);
			if (req->handleflags & (GPIOHANDLE_REQUEST_OUTPUT | GPIOHANDLE_REQUEST_OPEN_DRAIN |
						GPIOHANDLE_REQUEST_OPEN_SOURCE))
				return fail(EINVAL, ret);
			if (req->eventflags & ~uint32_t(GPIOEVENT_REQUEST_BOTH_EDGES))
				return fail(EINVAL, ret);
			Line &l = c->lines[req->lineoffset];
			if (l.requested || l.kernelHeld)
				return fail(EBUSY, ret);
			int p[2];
			if (pipe2(p, O_CLOEXEC) < 0 || size_t(p[0]) >= kMaxFd)
				return fail(EMFILE, ret);
			l.requested = true;
			l.output = false;
			l.activeLow = req->handleflags & GPIOHANDLE_REQUEST_ACTIVE_LOW;
			l.handleFlags = req->handleflags;
			l.eventFlags = req->eventflags;
			l.eventWriteFd = p[1];
			l.consumer = req->consumer_label;
			fds_[size_t(p[0])] = new Fd{Fd::EventFd, c, {req->lineoffset}, p[1]};
			req->fd = p[0];
			return true;
		}
		default:
			return fail(ENOTTY, ret);
		}
	}

	if (request == GPIOHANDLE_GET_LINE_VALUES_IOCTL) {
		auto *data = static_cast<gpiohandle_data *>(arg);
		for (size_t i = 0; i < f->offsets.size(); ++i) {
			const Line &l = c->lines[f->offsets[i]];
			data->values[i] = uint8_t(l.physical ^ int(l.activeLow));
		}
		return true;
	}
	if (request == GPIOHANDLE_SET_LINE_VALUES_IOCTL && f->kind == Fd::HandleFd) {
		auto *data = static_cast<gpiohandle_data *>(arg);
		for (unsigned o : f->offsets)
			if (!c->lines[o].output)
				return fail(EPERM, ret);
		/* A change of this handle's first line: what the test stalls on (one line a handle here). */
		const unsigned first = f->offsets[0];
		const int physFirst = (data->values[0] ? 1 : 0) ^ int(c->lines[first].activeLow);
		if (delayBeforeSet && physFirst != c->lines[first].physical) {
			auto delay = delayBeforeSet;
			lock.unlock();
			if (const int64_t d = delay(int(c->minor), first, physFirst); d > 0) {
				const timespec ts{time_t(d / 1'000'000'000), long(d % 1'000'000'000)};
				nanosleep(&ts, nullptr);
			}
			lock.lock();
		}
		std::array<std::pair<unsigned, int>, GPIOHANDLES_MAX> changed{};
		size_t nChanged = 0;
		const int64_t t = nowNs();
		for (size_t i = 0; i < f->offsets.size(); ++i) {
			Line &l = c->lines[f->offsets[i]];
			const int phys = (data->values[i] ? 1 : 0) ^ int(l.activeLow);
			if (phys == l.physical)
				continue;
			l.physical = phys;
			if (phys && l.rising.size() < l.rising.capacity())
				l.rising.push_back(t);
			changed[nChanged++] = {f->offsets[i], phys};
		}
		auto cb = onOutput;
		const int chip = c->minor;
		lock.unlock();
		if (cb)
			for (size_t i = 0; i < nChanged; ++i)
				cb(chip, changed[i].first, changed[i].second, t);
		return true;
	}
	return fail(ENOTTY, ret);
}

} // namespace relicscan::drivers::test

using relicscan::drivers::test::FakeGpioUapi;

extern "C" {

int relicscanFakeGpioOpen(const char *path, int, int *ret)
{
	return FakeGpioUapi::instance().open(path, *ret);
}

int relicscanFakeGpioClose(int fd, int *ret)
{
	return FakeGpioUapi::instance().close(fd, *ret);
}

int relicscanFakeGpioIoctl(int fd, unsigned long request, void *arg, int *ret)
{
	return FakeGpioUapi::instance().ioctl(fd, request, arg, *ret);
}

int relicscanFakeGpioStat(const char *path, struct stat *st, int *ret)
{
	return FakeGpioUapi::instance().stat(path, st, *ret);
}

int relicscanFakeGpioAccess(const char *path, int *ret)
{
	return FakeGpioUapi::instance().access(path, *ret);
}

int relicscanFakeGpioScandir(const char *dir, struct dirent ***names, int (*filter)(const struct dirent *),
			     int (*)(const struct dirent **, const struct dirent **), int *ret)
{
	return FakeGpioUapi::instance().scandir(dir, names, reinterpret_cast<int (*)(const void *)>(filter), *ret);
}

void relicscanFakeGpioCountAlloc(void)
{
	/* Before the instance exists (static init, its own construction) nothing is watched. */
	if (FakeGpioUapi *f = relicscan::drivers::test::gInstance.load(std::memory_order_acquire))
		f->countAlloc();
}

void relicscanFakeGpioNoteAlloc(void *p, size_t n, void *caller)
{
	if (FakeGpioUapi *f = relicscan::drivers::test::gInstance.load(std::memory_order_acquire))
		f->noteAlloc(p, n, caller);
}
}

/*
 * The only file that calls libgpiod (1.6, its C API: the C++ bindings allocate a line_bulk and a
 * vector on every set_value and event_wait, twice a step on the stepping thread). A port to
 * libgpiod 2 rewrites this file and nothing else. Nothing on the stepping path (setValue,
 * getValue, waitEdge) allocates: a map lookup, then one ioctl, ppoll or read.
 */
#include "relicscan/drivers/gpiod/gpiod_chip.h"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <dirent.h>
#include <link.h>
#include <malloc.h>
#include <map>
#include <sys/mman.h>
#include <unistd.h>

#include <gpiod.h>
#include <malloc.h>

#include "relicscan/common/log.h"
#include "relicscan/drivers/step_executor.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("gpiod");
	return l;
}

constexpr size_t kMaxLibraryText = 256 * 1024; // libgpiod 1.6's is about 30 KiB

/* An address in a mapped page of this process (mincore fails with ENOMEM for others). */
bool mappedPage(uintptr_t address)
{
	static const auto page = uintptr_t(sysconf(_SC_PAGESIZE));
	if (address < page || address > (uintptr_t(1) << 47))
		return false;
	unsigned char resident = 0;
	return mincore(reinterpret_cast<void *>(address & ~(page - 1)), page, &resident) == 0;
}

/* The executable segment of the shared object that holds address (its code). */
std::pair<const void *, size_t> libraryText(const void *address)
{
	struct Search {
		uintptr_t address;
		std::pair<const void *, size_t> found{nullptr, 0};
	} search{reinterpret_cast<uintptr_t>(address)};
	dl_iterate_phdr(
		[](dl_phdr_info *info, size_t, void *data) {
			auto *s = static_cast<Search *>(data);
			for (int i = 0; i < info->dlpi_phnum; ++i) {
				const ElfW(Phdr) &ph = info->dlpi_phdr[i];
				if (ph.p_type != PT_LOAD || !(ph.p_flags & PF_X))
					continue;
				const uintptr_t begin = info->dlpi_addr + ph.p_vaddr;
				if (s->address >= begin && s->address < begin + ph.p_memsz) {
					s->found = {reinterpret_cast<const void *>(begin), size_t(ph.p_memsz)};
					return 1;
				}
			}
			return 0;
		},
		&search);
	return search.found;
}

int lastErrno()
{
	return errno > 0 ? -errno : -EIO;
}

int flagsOf(const GpioLineConfig &line)
{
	int flags = 0;
	if (line.activeLow)
		flags |= GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW;
	switch (line.bias) {
	case GpioBias::AsIs:
		break;
	case GpioBias::PullUp:
		flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
		break;
	case GpioBias::PullDown:
		flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN;
		break;
	case GpioBias::Disabled:
		flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_DISABLE;
		break;
	}
	return flags;
}

class GpiodChip : public GpioChip
{
public:
	GpiodChip(gpiod_chip *chip, std::string path) : chip_(chip), path_(std::move(path)) {}
	~GpiodChip() override
	{
		for (auto &[handle, line] : lines_)
			gpiod_line_release(line);
		gpiod_chip_close(chip_); // closes the chip's fd (line fds went with their release)
	}

	std::string path() const override { return path_; }
	unsigned lineCount() const override { return gpiod_chip_num_lines(chip_); }

	int requestOutput(const GpioLineConfig &config, bool initialActive, int &handle) override
	{
		return request(config, GPIOD_LINE_REQUEST_DIRECTION_OUTPUT, initialActive, handle);
	}

	int requestInput(const GpioLineConfig &config, bool edgeEvents, int &handle) override
	{
		return request(config,
			       edgeEvents ? GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES : GPIOD_LINE_REQUEST_DIRECTION_INPUT,
			       false, handle);
	}

	RELICSCAN_STEPPING_CODE int setValue(int handle, bool active) override
	{
		gpiod_line *line = find(handle);
		if (!line)
			return -EBADF;
		return gpiod_line_set_value(line, active ? 1 : 0) < 0 ? lastErrno() : 0;
	}

	RELICSCAN_STEPPING_CODE int getValue(int handle, bool &active) override
	{
		gpiod_line *line = find(handle);
		if (!line)
			return -EBADF;
		const int v = gpiod_line_get_value(line);
		if (v < 0)
			return lastErrno();
		active = v != 0;
		return 0;
	}

	RELICSCAN_STEPPING_CODE int waitEdge(int handle, int64_t timeoutNs, GpioEdgeEvent &event) override
	{
		gpiod_line *line = find(handle);
		if (!line)
			return -EBADF;
		const int64_t t = std::max<int64_t>(0, timeoutNs);
		const timespec ts{time_t(t / 1'000'000'000), long(t % 1'000'000'000)};
		const int ready = gpiod_line_event_wait(line, &ts);
		if (ready < 0)
			return lastErrno();
		if (ready == 0)
			return -ETIMEDOUT;
		gpiod_line_event e;
		if (gpiod_line_event_read(line, &e) < 0)
			return lastErrno();
		event.rising = e.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
		event.timestampNs = int64_t(e.ts.tv_sec) * 1'000'000'000 + e.ts.tv_nsec;
		return 0;
	}

	std::vector<std::pair<const void *, size_t>> steppingMemory() const override
	{
		/* gpiod_line and gpiod_chip are opaque: their first 256 bytes hold what a value or an
		 * event call reads (the fd, the state); the map's nodes are found through it. */
		std::vector<std::pair<const void *, size_t>> m{{chip_, 256}};
		for (const auto &entry : lines_) {
			m.push_back({entry.second, 256});
			m.push_back({&entry, sizeof(entry)});
			/* and what a line points to: libgpiod 1.6 keeps the request's fd in a line_fd_handle
			 * of its own (malloc'ed at the request, read by every value call). The struct is
			 * opaque, so each aligned word of it that is the address of a mapped page has that
			 * page locked (its chip, its fd handle; at most a page or two more than needed). */
			const auto *words = reinterpret_cast<const uintptr_t *>(entry.second);
			/* Only the words of the struct itself: libgpiod 1.6 mallocs each line on its own
			 * (gpiod_chip_get_line), 112 bytes in 1.6.3; past them is another allocation. */
			const size_t bytes = std::min<size_t>(256, malloc_usable_size(entry.second));
			for (size_t i = 0; i < bytes / sizeof(uintptr_t); ++i)
				if (mappedPage(words[i]))
					m.push_back({reinterpret_cast<const void *>(words[i]), 16});
		}
		/* libgpiod's own code (gpiod_line_set_value and what it calls: a few pages). */
		/* Not when libgpiod is linked in statically: that segment is the whole program's. */
		if (const auto text = libraryText(reinterpret_cast<const void *>(&gpiod_line_set_value));
		    text.second && text.second <= kMaxLibraryText)
			m.push_back(text);
		return m;
	}

	void release(int handle) override
	{
		auto it = lines_.find(handle);
		if (it == lines_.end())
			return;
		gpiod_line_release(it->second);
		lines_.erase(it);
	}

private:
	int request(const GpioLineConfig &config, int type, bool initialActive, int &handle)
	{
		if (config.offset < 0)
			return -EINVAL;
		gpiod_line *line = gpiod_chip_get_line(chip_, unsigned(config.offset));
		if (!line)
			return lastErrno();
		gpiod_line_request_config req{};
		req.consumer = kGpioConsumer;
		req.request_type = type;
		req.flags = flagsOf(config);
		if (gpiod_line_request(line, &req, initialActive ? 1 : 0) < 0) {
			const int err = lastErrno();
			logger()->debug("{}: line {}: {}", path_, config.offset, errorName(err));
			return err;
		}
		handle = nextHandle_++;
		lines_.emplace(handle, line);
		logger()->debug("{}: line {} requested (type {}, active {})", path_, config.offset, type,
				config.activeLow ? "low" : "high");
		return 0;
	}

	RELICSCAN_STEPPING_CODE gpiod_line *find(int handle)
	{
		auto it = lines_.find(handle);
		return it == lines_.end() ? nullptr : it->second;
	}

	gpiod_chip *chip_;
	std::string path_;
	std::map<int, gpiod_line *> lines_; // owned by chip_
	int nextHandle_ = 1;
};

bool allDigits(const std::string &s)
{
	return !s.empty() && s.size() < 6 && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

/* /dev/gpiochip*, sorted (scandir, as libgpiod's own iterator lists them). */
std::vector<std::string> chipNames(int &error)
{
	dirent **names = nullptr;
	const int n = scandir(
		"/dev", &names, [](const dirent *d) { return std::strncmp(d->d_name, "gpiochip", 8) == 0 ? 1 : 0; },
		alphasort);
	std::vector<std::string> out;
	error = n < 0 ? lastErrno() : 0;
	for (int i = 0; i < n; ++i) {
		out.emplace_back(names[i]->d_name);
		free(names[i]);
	}
	free(names);
	return out;
}

} // namespace

Result<std::unique_ptr<GpioChip>> openGpiodChip(const std::string &target)
{
	using R = Result<std::unique_ptr<GpioChip>>;
	if (target.empty())
		return R::failure(-EINVAL, "no GPIO chip given (a path, a number, a name or a label)");
	std::string path;
	if (target.find('/') != std::string::npos)
		path = target;
	else if (allDigits(target))
		path = "/dev/gpiochip" + std::to_string(std::strtoul(target.c_str(), nullptr, 10));
	else if (target.rfind("gpiochip", 0) == 0)
		path = "/dev/" + target;
	if (!path.empty()) {
		errno = 0;
		gpiod_chip *chip = gpiod_chip_open(path.c_str());
		if (!chip) {
			const int err = lastErrno();
			return R::failure(err, path + ": " + errorName(err) +
						       (err == -ENOTTY ? " (not a GPIO chip)" :
							err == -EACCES ? " (is the user in the gpio group?)" : ""));
		}
		return R(std::make_unique<GpiodChip>(chip, path));
	}

	/* A label: "pinctrl-rp1" names the Raspberry Pi 5's header chip whatever its number. */
	int error = 0;
	std::string seen;
	for (const auto &name : chipNames(error)) {
		const std::string p = "/dev/" + name;
		gpiod_chip *chip = gpiod_chip_open(p.c_str());
		if (!chip) {
			seen += (seen.empty() ? "" : ", ") + name + " (" + errorName(lastErrno()) + ")";
			continue;
		}
		const std::string label = gpiod_chip_label(chip);
		if (label == target) {
			logger()->debug("GPIO chip '{}' is {}", target, p);
			return R(std::make_unique<GpiodChip>(chip, p));
		}
		seen += (seen.empty() ? "" : ", ") + name + " [" + label + "]";
		gpiod_chip_close(chip);
	}
	return R::failure(-ENOENT, "no GPIO chip with the label '" + target + "' (there are: " +
					   (seen.empty() ? std::string("none") : seen) + ")");
}

Result<std::vector<GpioChipInfo>> listGpiodChips()
{
	using R = Result<std::vector<GpioChipInfo>>;
	int error = 0;
	const auto names = chipNames(error);
	if (error)
		return R::failure(error, "/dev: " + errorName(error));
	if (names.empty())
		return R::failure(-ENOENT, "no /dev/gpiochip* (no GPIO controller, or gpio-cdev missing)");
	std::vector<GpioChipInfo> chips;
	for (const auto &name : names) {
		GpioChipInfo info;
		info.path = "/dev/" + name;
		info.name = name;
		gpiod_chip *chip = gpiod_chip_open(info.path.c_str());
		if (!chip) {
			info.label = "(unreadable: " + errorName(lastErrno()) + ")";
			chips.push_back(std::move(info));
			continue;
		}
		info.name = gpiod_chip_name(chip);
		info.label = gpiod_chip_label(chip);
		for (unsigned i = 0; i < gpiod_chip_num_lines(chip); ++i) {
			gpiod_line *line = gpiod_chip_get_line(chip, i);
			if (!line)
				continue;
			GpioLineInfo li;
			li.offset = i;
			if (const char *n = gpiod_line_name(line))
				li.name = n;
			if (const char *c = gpiod_line_consumer(line))
				li.consumer = c;
			li.output = gpiod_line_direction(line) == GPIOD_LINE_DIRECTION_OUTPUT;
			li.activeLow = gpiod_line_active_state(line) == GPIOD_LINE_ACTIVE_STATE_LOW;
			li.used = gpiod_line_is_used(line);
			info.lines.push_back(std::move(li));
		}
		gpiod_chip_close(chip);
		chips.push_back(std::move(info));
	}
	return chips;
}

} // namespace relicscan::drivers

#include "relicscan/drivers/v4l2/v4l2_io.h"

#include <algorithm>
#include <cerrno>
#include <fcntl.h>
#include <filesystem>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

namespace {

class SystemV4l2Io : public V4l2Io
{
public:
	int open(const std::string &path) override
	{
		int fd = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
		return fd < 0 ? -errno : fd;
	}

	void close(int fd) override { ::close(fd); }

	int ioctl(int fd, unsigned long request, void *arg) override
	{
		int ret;
		do {
			ret = ::ioctl(fd, request, arg);
		} while (ret < 0 && errno == EINTR);
		return ret < 0 ? -errno : ret;
	}

	int mmap(int fd, size_t length, int64_t offset, void *&address) override
	{
		void *p = ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, off_t(offset));
		if (p == MAP_FAILED)
			return -errno;
		address = p;
		return 0;
	}

	void munmap(void *address, size_t length) override { ::munmap(address, length); }

	int poll(int fd, short events, int timeoutMs, short &revents) override
	{
		pollfd p{fd, events, 0};
		int ret;
		do {
			ret = ::poll(&p, 1, timeoutMs);
		} while (ret < 0 && errno == EINTR);
		if (ret < 0)
			return -errno;
		revents = p.revents;
		return ret;
	}

	int64_t nowNs() override { return monotonicNowNs(); }

	std::vector<std::string> listDevices() override
	{
		std::vector<std::string> out;
		std::error_code ec;
		for (const auto &e : std::filesystem::directory_iterator("/dev", ec)) {
			const std::string name = e.path().filename().string();
			if (name.rfind("video", 0) == 0)
				out.push_back(e.path().string());
		}
		std::sort(out.begin(), out.end());
		return out;
	}
};

} // namespace

std::unique_ptr<V4l2Io> makeSystemV4l2Io()
{
	return std::make_unique<SystemV4l2Io>();
}

} // namespace relicscan::drivers

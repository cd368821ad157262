#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace relicscan::drivers {

/*
 * The seam between the V4L2 driver and the kernel: the system calls it makes, nothing else.
 * Every call returns >= 0 or a negative errno (no errno variable). SystemV4l2Io makes the real
 * calls; tests give a scripted device.
 */
class V4l2Io
{
public:
	virtual ~V4l2Io() = default;

	virtual int open(const std::string &path) = 0; // fd, O_RDWR | O_NONBLOCK | O_CLOEXEC
	virtual void close(int fd) = 0;
	virtual int ioctl(int fd, unsigned long request, void *arg) = 0; // EINTR retried
	virtual int mmap(int fd, size_t length, int64_t offset, void *&address) = 0;
	virtual void munmap(void *address, size_t length) = 0;
	/* 0 on timeout, else > 0 with revents set. */
	virtual int poll(int fd, short events, int timeoutMs, short &revents) = 0;
	/* CLOCK_MONOTONIC, the clock of the buffer timestamps (a fake moves it on poll timeouts). */
	virtual int64_t nowNs() = 0;
	/* The /dev/video* nodes, sorted. */
	virtual std::vector<std::string> listDevices() = 0;
};

std::unique_ptr<V4l2Io> makeSystemV4l2Io();

} // namespace relicscan::drivers

#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace relicscan::drivers::test {

/*
 * A USB camera as libcamera 0.0.3's UVC pipeline handler finds and drives it, faked at the
 * process's boundary: libudev's enumerator (the udev_* calls libcamera makes), the media
 * controller /dev/media0 (MEDIA_IOC_DEVICE_INFO, MEDIA_IOC_G_TOPOLOGY: one default V4L2 entity
 * and its interface), the capture node /dev/video0 through the raw syscall()s libcamera uses
 * for V4L2 (QUERYCAP, ENUM_FMT, ENUM_FRAMESIZES, G/TRY/S_FMT, QUERY_EXT_CTRL, QUERYMENU,
 * S_EXT_CTRLS, REQBUFS, QUERYBUF, EXPBUF (memfd "dmabufs"), QBUF/DQBUF with DMABUF memory,
 * STREAMON/OFF), stat of the nodes, and the sysfs path its camera id is made of (realpath of
 * /sys/dev/char/81:0/device to a real directory holding idVendor, idProduct, firmware_node).
 *
 * Frames: while streaming, a frame thread fills the oldest queued buffer every frame period
 * with the frame function's YUYV bytes, stamps it (CLOCK_MONOTONIC, when its readout began, as
 * uvcvideo does) and makes the node readable (a pipe: libcamera's own poll runs on it).
 */
class FakeUvcUapi
{
public:
	static FakeUvcUapi &instance();

	/* Adds the camera (idempotent); clears frames, faults and the control log. */
	void reset();

	uint32_t width = 640, height = 480;
	double fps = 30.0;
	/* YUYV bytes of frame k (width * 2 bytes a row); the default: luma = (x + y + k) & 0xff. */
	std::function<void(uint64_t k, uint8_t *yuyv)> frameContent;
	std::atomic<int> errorFrames{0};   // the next N frames come with V4L2_BUF_FLAG_ERROR

	struct Frame {
		uint64_t k = 0;         // frames made since reset(): what frameContent draws
		uint32_t sequence = 0;  // V4L2's: from 0 at each STREAMON
		int64_t timestampNs = 0;
		bool error = false;
	};
	std::vector<Frame> frames() const;
	/* V4L2 control values the node was set to (S_EXT_CTRLS), last first, by control id. */
	std::map<uint32_t, int32_t> controlValues() const;
	bool streaming() const;
	int openFds() const;
	std::vector<std::string> unknownIoctls() const;

	// The shim's entry points: each true when the call was the fake's.
	bool open(const char *path, int &ret);
	bool close(int fd, int &ret);
	bool ioctl(int fd, unsigned long request, void *arg, int &ret);
	bool stat(const char *path, void *st, int &ret);
	bool realpath(const char *path, char *resolved, char *&ret);
	bool lockf(int fd, int &ret);
	std::string sysfsDir() const { return sysfs_; }

private:
	FakeUvcUapi();
	void frameLoop();
	int mediaIoctl(unsigned long request, void *arg);
	int videoIoctl(unsigned long request, void *arg);

	struct Buffer {
		int dmabuf = -1;   // the memfd behind an exported MMAP buffer
		int queuedFd = -1; // the fd QBUF gave (DMABUF memory)
		bool queued = false;
		bool done = false;
		uint32_t bytesused = 0;
		uint32_t sequence = 0;
		int64_t timestampNs = 0;
		bool error = false;
	};

	mutable std::mutex mutex_;
	std::condition_variable wake_;
	std::thread frameThread_;
	bool added_ = false;
	std::string sysfs_;
	std::vector<int> mediaFds_, videoFds_;
	int videoWrite_ = -1; // write end of the open video fd's pipe
	uint32_t memory_ = 0;
	std::vector<Buffer> buffers_;
	std::vector<int> queueOrder_, doneOrder_;
	bool streaming_ = false;
	int64_t nextFrameNs_ = 0;
	uint64_t frameCount_ = 0;
	uint32_t sequence_ = 0;
	std::vector<Frame> frames_;
	std::map<uint32_t, int32_t> controls_;
	std::vector<std::string> unknown_;
};

} // namespace relicscan::drivers::test

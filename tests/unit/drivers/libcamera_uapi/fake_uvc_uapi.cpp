#include "fake_uvc_uapi.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <linux/media.h>
#include <linux/videodev2.h>

extern "C" long relicscanRawSyscall(long n, long a, long b, long c, long d, long e, long f);

namespace relicscan::drivers::test {

namespace {

constexpr const char *kMediaNode = "/dev/media0";
constexpr const char *kVideoNode = "/dev/video0";
constexpr unsigned kMediaMajor = 237, kVideoMajor = 81;
constexpr uint32_t kMaxBuffers = 32;

int64_t nowNs()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

long raw(long n, long a = 0, long b = 0, long c = 0, long d = 0)
{
	return relicscanRawSyscall(n, a, b, c, d, 0, 0);
}

int rawOpen(const char *path, int flags, int mode = 0)
{
	return int(raw(SYS_openat, AT_FDCWD, long(path), flags, mode));
}

void writeFile(const std::string &path, const std::string &text)
{
	const int fd = rawOpen(path.c_str(), O_CREAT | O_WRONLY | O_TRUNC | O_CLOEXEC, 0644);
	if (fd < 0)
		return;
	(void)!raw(SYS_write, fd, long(text.data()), long(text.size()));
	raw(SYS_close, fd);
}

void mkdirs(const std::string &path)
{
	for (size_t i = 1; i <= path.size(); ++i)
		if (i == path.size() || path[i] == '/')
			raw(SYS_mkdirat, AT_FDCWD, long(path.substr(0, i).c_str()), 0755);
}

struct Ctrl {
	uint32_t id;
	uint32_t type;
	const char *name;
	int64_t min, max, step, def;
};

/* A Logitech C920's, as uvcvideo reports them (a subset). */
const std::vector<Ctrl> &ctrls()
{
	static const std::vector<Ctrl> c = {
		{V4L2_CID_BRIGHTNESS, V4L2_CTRL_TYPE_INTEGER, "Brightness", 0, 255, 1, 128},
		{V4L2_CID_CONTRAST, V4L2_CTRL_TYPE_INTEGER, "Contrast", 0, 255, 1, 128},
		{V4L2_CID_SATURATION, V4L2_CTRL_TYPE_INTEGER, "Saturation", 0, 255, 1, 128},
		{V4L2_CID_GAIN, V4L2_CTRL_TYPE_INTEGER, "Gain", 0, 255, 1, 0},
		{V4L2_CID_EXPOSURE_AUTO, V4L2_CTRL_TYPE_MENU, "Auto Exposure", 0, 3, 1, 3},
		{V4L2_CID_EXPOSURE_ABSOLUTE, V4L2_CTRL_TYPE_INTEGER, "Exposure Time, Absolute", 3, 2047, 1, 250},
	};
	return c;
}

const std::vector<std::pair<uint32_t, uint32_t>> kSizes = {{640, 480}, {320, 240}};

} // namespace

FakeUvcUapi::FakeUvcUapi() = default;

FakeUvcUapi &FakeUvcUapi::instance()
{
	static FakeUvcUapi *f = new FakeUvcUapi; // never destroyed: libcamera's threads may call it at exit
	return *f;
}

void FakeUvcUapi::reset()
{
	std::lock_guard lock(mutex_);
	if (!added_) {
		char tmpl[] = "/tmp/relicscan-fake-sysfs-XXXXXX";
		if (mkdtemp(tmpl))
			sysfs_ = tmpl;
		/* The USB interface of the camera, and what libcamera reads around it. */
		const std::string usb = sysfs_ + "/devices/pci0000:00/0000:00:14.0/usb1/1-2";
		mkdirs(usb + "/1-2:1.0");
		writeFile(usb + "/idVendor", "046d\n");
		writeFile(usb + "/idProduct", "082d\n");
		writeFile(usb + "/removable", "removable\n");
		mkdirs(sysfs_ + "/devices/pci0000:00/0000:00:14.0/firmware_node");
		writeFile(sysfs_ + "/devices/pci0000:00/0000:00:14.0/firmware_node/path", "\\_SB_.PCI0.XHC_\n");
		added_ = true;
		frameThread_ = std::thread([this] { frameLoop(); });
	}
	frameContent = nullptr;
	errorFrames = 0;
	frames_.clear();
	controls_.clear();
	unknown_.clear();
	frameCount_ = 0;
	for (const Ctrl &c : ctrls())
		controls_[c.id] = int32_t(c.def);
}

std::vector<FakeUvcUapi::Frame> FakeUvcUapi::frames() const
{
	std::lock_guard lock(mutex_);
	return frames_;
}

std::map<uint32_t, int32_t> FakeUvcUapi::controlValues() const
{
	std::lock_guard lock(mutex_);
	return controls_;
}

bool FakeUvcUapi::streaming() const
{
	std::lock_guard lock(mutex_);
	return streaming_;
}

int FakeUvcUapi::openFds() const
{
	std::lock_guard lock(mutex_);
	return int(mediaFds_.size() + videoFds_.size());
}

std::vector<std::string> FakeUvcUapi::unknownIoctls() const
{
	std::lock_guard lock(mutex_);
	return unknown_;
}

void FakeUvcUapi::frameLoop()
{
	std::unique_lock lock(mutex_);
	for (;;) {
		if (!streaming_) {
			wake_.wait(lock);
			continue;
		}
		const int64_t t = nowNs();
		if (t < nextFrameNs_) {
			wake_.wait_for(lock, std::chrono::nanoseconds(nextFrameNs_ - t));
			continue;
		}
		/* Frame k: its readout begins now (uvcvideo stamps the first packet: SOE). */
		const uint64_t k = frameCount_++;
		const uint32_t sequence = sequence_++;
		const int64_t stamp = nextFrameNs_;
		nextFrameNs_ += int64_t(1e9 / fps);
		if (queueOrder_.empty())
			continue; // no buffer queued: the frame is dropped, its sequence number used
		const int index = queueOrder_.front();
		queueOrder_.erase(queueOrder_.begin());
		Buffer &b = buffers_[size_t(index)];
		const uint32_t size = width * height * 2;
		std::vector<uint8_t> yuyv(size);
		if (frameContent)
			frameContent(k, yuyv.data());
		else
			for (uint32_t y = 0; y < height; ++y)
				for (uint32_t x = 0; x < width; ++x) {
					yuyv[(size_t(y) * width + x) * 2] = uint8_t((x + y + k) & 0xff);
					yuyv[(size_t(y) * width + x) * 2 + 1] = 128;
				}
		const int fd = b.queuedFd >= 0 ? b.queuedFd : b.dmabuf;
		(void)!raw(SYS_pwrite64, fd, long(yuyv.data()), long(size), 0);
		b.queued = false;
		b.done = true;
		b.bytesused = size;
		b.sequence = sequence;
		b.timestampNs = stamp;
		b.error = errorFrames > 0;
		if (b.error)
			--errorFrames;
		frames_.push_back({k, sequence, stamp, b.error});
		doneOrder_.push_back(index);
		const char one = 1;
		(void)!raw(SYS_write, videoWrite_, long(&one), 1);
	}
}

bool FakeUvcUapi::open(const char *path, int &ret)
{
	if (!path || (std::strcmp(path, kMediaNode) != 0 && std::strcmp(path, kVideoNode) != 0))
		return false;
	std::lock_guard lock(mutex_);
	if (!added_)
		return false;
	if (std::strcmp(path, kMediaNode) == 0) {
		ret = rawOpen("/dev/null", O_RDWR | O_CLOEXEC);
		mediaFds_.push_back(ret);
		return true;
	}
	if (!videoFds_.empty()) {
		errno = EBUSY; // one streaming user at a time (uvcvideo allows more, not to stream)
		ret = -1;
		return true;
	}
	int p[2];
	if (raw(SYS_pipe2, long(p), O_CLOEXEC | O_NONBLOCK) < 0) {
		ret = -1;
		return true;
	}
	videoFds_.push_back(p[0]);
	videoWrite_ = p[1];
	ret = p[0];
	return true;
}

bool FakeUvcUapi::close(int fd, int &ret)
{
	std::lock_guard lock(mutex_);
	if (auto it = std::find(mediaFds_.begin(), mediaFds_.end(), fd); it != mediaFds_.end()) {
		mediaFds_.erase(it);
		ret = int(raw(SYS_close, fd));
		return true;
	}
	if (auto it = std::find(videoFds_.begin(), videoFds_.end(), fd); it != videoFds_.end()) {
		videoFds_.erase(it);
		/* The file's buffers and stream go with it (vb2_fop_release). */
		streaming_ = false;
		for (auto &b : buffers_)
			if (b.dmabuf >= 0)
				raw(SYS_close, b.dmabuf);
		buffers_.clear();
		queueOrder_.clear();
		doneOrder_.clear();
		raw(SYS_close, videoWrite_);
		videoWrite_ = -1;
		ret = int(raw(SYS_close, fd));
		return true;
	}
	return false;
}

bool FakeUvcUapi::stat(const char *path, void *out, int &ret)
{
	if (!path)
		return false;
	const bool media = std::strcmp(path, kMediaNode) == 0, video = std::strcmp(path, kVideoNode) == 0;
	if (!media && !video)
		return false;
	auto *st = static_cast<struct stat *>(out);
	std::memset(st, 0, sizeof(*st));
	st->st_mode = S_IFCHR | 0660;
	st->st_rdev = media ? makedev(kMediaMajor, 0) : makedev(kVideoMajor, 0);
	ret = 0;
	return true;
}

bool FakeUvcUapi::realpath(const char *path, char *resolved, char *&ret)
{
	if (!path || std::strcmp(path, "/sys/dev/char/81:0/device") != 0)
		return false;
	const std::string real = sysfs_ + "/devices/pci0000:00/0000:00:14.0/usb1/1-2/1-2:1.0";
	ret = resolved ? resolved : static_cast<char *>(std::malloc(PATH_MAX));
	std::snprintf(ret, PATH_MAX, "%s", real.c_str());
	return true;
}

bool FakeUvcUapi::lockf(int fd, int &ret)
{
	std::lock_guard lock(mutex_);
	if (std::find(mediaFds_.begin(), mediaFds_.end(), fd) == mediaFds_.end())
		return false;
	ret = 0;
	return true;
}

bool FakeUvcUapi::ioctl(int fd, unsigned long request, void *arg, int &ret)
{
	std::lock_guard lock(mutex_);
	int err;
	if (std::find(mediaFds_.begin(), mediaFds_.end(), fd) != mediaFds_.end())
		err = mediaIoctl(request, arg);
	else if (std::find(videoFds_.begin(), videoFds_.end(), fd) != videoFds_.end())
		err = videoIoctl(request, arg);
	else
		return false;
	wake_.notify_all();
	ret = err ? -1 : 0;
	if (err)
		errno = err;
	return true;
}

int FakeUvcUapi::mediaIoctl(unsigned long request, void *arg)
{
	/* Entity 1: the video node (default, with interface 2 linked); entity 3: the camera (a
	 * source pad 5 linked to the node's sink pad 4 by data link 6); interface link 7. */
	switch (request) {
	case MEDIA_IOC_DEVICE_INFO: {
		auto *info = static_cast<media_device_info *>(arg);
		std::memset(info, 0, sizeof(*info));
		std::snprintf(info->driver, sizeof(info->driver), "uvcvideo");
		std::snprintf(info->model, sizeof(info->model), "HD Pro Webcam C920");
		std::snprintf(info->bus_info, sizeof(info->bus_info), "usb-0000:00:14.0-2");
		info->media_version = (6 << 16) | (1 << 8);
		info->driver_version = info->media_version;
		return 0;
	}
	case MEDIA_IOC_G_TOPOLOGY: {
		auto *t = static_cast<media_v2_topology *>(arg);
		t->topology_version = 1;
		const bool fill = t->ptr_entities != 0;
		if (fill && (t->num_entities < 2 || t->num_interfaces < 1 || t->num_pads < 2 || t->num_links < 2))
			return ENOSPC;
		t->num_entities = 2;
		t->num_interfaces = 1;
		t->num_pads = 2;
		t->num_links = 2;
		if (!fill)
			return 0;
		auto *e = reinterpret_cast<media_v2_entity *>(uintptr_t(t->ptr_entities));
		std::memset(e, 0, 2 * sizeof(*e));
		e[0].id = 1;
		std::snprintf(e[0].name, sizeof(e[0].name), "HD Pro Webcam C920");
		e[0].function = MEDIA_ENT_F_IO_V4L;
		e[0].flags = MEDIA_ENT_FL_DEFAULT;
		e[1].id = 3;
		std::snprintf(e[1].name, sizeof(e[1].name), "Extension 4");
		e[1].function = MEDIA_ENT_F_CAM_SENSOR;
		auto *i = reinterpret_cast<media_v2_interface *>(uintptr_t(t->ptr_interfaces));
		std::memset(i, 0, sizeof(*i));
		i[0].id = 2;
		i[0].intf_type = MEDIA_INTF_T_V4L_VIDEO;
		i[0].devnode.major = kVideoMajor;
		i[0].devnode.minor = 0;
		if (t->ptr_pads) {
			auto *p = reinterpret_cast<media_v2_pad *>(uintptr_t(t->ptr_pads));
			std::memset(p, 0, 2 * sizeof(*p));
			p[0] = {4, 1, MEDIA_PAD_FL_SINK, 0, {}};
			p[1] = {5, 3, MEDIA_PAD_FL_SOURCE, 0, {}};
		}
		if (t->ptr_links) {
			auto *l = reinterpret_cast<media_v2_link *>(uintptr_t(t->ptr_links));
			std::memset(l, 0, 2 * sizeof(*l));
			l[0] = {6, 5, 4, MEDIA_LNK_FL_DATA_LINK | MEDIA_LNK_FL_ENABLED | MEDIA_LNK_FL_IMMUTABLE, {}};
			l[1] = {7, 2, 1, MEDIA_LNK_FL_INTERFACE_LINK | MEDIA_LNK_FL_ENABLED | MEDIA_LNK_FL_IMMUTABLE, {}};
		}
		return 0;
	}
	default: {
		char b[32];
		std::snprintf(b, sizeof(b), "media 0x%lx", request);
		unknown_.push_back(b);
		return ENOTTY;
	}
	}
}

int FakeUvcUapi::videoIoctl(unsigned long request, void *arg)
{
	auto fillPix = [&](v4l2_pix_format &pix) {
		auto best = kSizes.front();
		for (const auto &s : kSizes)
			if (s.first == pix.width && s.second == pix.height)
				best = s;
		pix.width = best.first;
		pix.height = best.second;
		pix.pixelformat = V4L2_PIX_FMT_YUYV;
		pix.field = V4L2_FIELD_NONE;
		pix.bytesperline = pix.width * 2;
		pix.sizeimage = pix.bytesperline * pix.height;
		pix.colorspace = V4L2_COLORSPACE_SRGB;
		pix.priv = 0;
		pix.flags = 0;
	};
	switch (request) {
	case VIDIOC_QUERYCAP: {
		auto *c = static_cast<v4l2_capability *>(arg);
		std::memset(c, 0, sizeof(*c));
		std::snprintf(reinterpret_cast<char *>(c->driver), sizeof(c->driver), "uvcvideo");
		std::snprintf(reinterpret_cast<char *>(c->card), sizeof(c->card), "HD Pro Webcam C920");
		std::snprintf(reinterpret_cast<char *>(c->bus_info), sizeof(c->bus_info), "usb-0000:00:14.0-2");
		c->version = (6 << 16) | (1 << 8);
		c->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING | V4L2_CAP_EXT_PIX_FORMAT;
		c->capabilities = c->device_caps | V4L2_CAP_META_CAPTURE | V4L2_CAP_DEVICE_CAPS;
		return 0;
	}
	case VIDIOC_ENUM_FMT: {
		auto *f = static_cast<v4l2_fmtdesc *>(arg);
		if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || f->index > 0)
			return EINVAL;
		f->pixelformat = V4L2_PIX_FMT_YUYV;
		f->flags = 0;
		std::snprintf(reinterpret_cast<char *>(f->description), sizeof(f->description), "YUYV 4:2:2");
		return 0;
	}
	case VIDIOC_ENUM_FRAMESIZES: {
		auto *s = static_cast<v4l2_frmsizeenum *>(arg);
		if (s->pixel_format != V4L2_PIX_FMT_YUYV || s->index >= kSizes.size())
			return EINVAL;
		s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
		s->discrete.width = kSizes[s->index].first;
		s->discrete.height = kSizes[s->index].second;
		return 0;
	}
	case VIDIOC_ENUM_FRAMEINTERVALS: {
		auto *i = static_cast<v4l2_frmivalenum *>(arg);
		if (i->index > 0)
			return EINVAL;
		i->type = V4L2_FRMIVAL_TYPE_DISCRETE;
		i->discrete = {1, uint32_t(fps)};
		return 0;
	}
	case VIDIOC_G_FMT:
	case VIDIOC_TRY_FMT:
	case VIDIOC_S_FMT: {
		auto *f = static_cast<v4l2_format *>(arg);
		if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE)
			return EINVAL;
		if (request == VIDIOC_G_FMT) {
			f->fmt.pix.width = width;
			f->fmt.pix.height = height;
		}
		if (request == VIDIOC_S_FMT && !buffers_.empty())
			return EBUSY; // vb2: buffers allocated
		fillPix(f->fmt.pix);
		if (request == VIDIOC_S_FMT) {
			width = f->fmt.pix.width;
			height = f->fmt.pix.height;
		}
		return 0;
	}
	case VIDIOC_G_PARM:
	case VIDIOC_S_PARM: {
		auto *p = static_cast<v4l2_streamparm *>(arg);
		p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
		p->parm.capture.timeperframe = {1, uint32_t(fps)};
		return 0;
	}
	case VIDIOC_QUERY_EXT_CTRL: {
		auto *q = static_cast<v4l2_query_ext_ctrl *>(arg);
		const bool next = q->id & (V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND);
		const uint32_t id = q->id & ~uint32_t(V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND);
		const Ctrl *found = nullptr;
		for (const Ctrl &c : ctrls())
			if (next ? (c.id > id && (!found || c.id < found->id)) : c.id == id)
				found = &c;
		if (!found)
			return EINVAL;
		std::memset(q, 0, sizeof(*q));
		q->id = found->id;
		q->type = found->type;
		std::snprintf(q->name, sizeof(q->name), "%s", found->name);
		q->minimum = found->min;
		q->maximum = found->max;
		q->step = uint64_t(found->step);
		q->default_value = found->def;
		q->elem_size = 4;
		q->elems = 1;
		return 0;
	}
	case VIDIOC_QUERYMENU: {
		auto *m = static_cast<v4l2_querymenu *>(arg);
		if (m->id != V4L2_CID_EXPOSURE_AUTO || (m->index != V4L2_EXPOSURE_MANUAL && m->index != V4L2_EXPOSURE_APERTURE_PRIORITY))
			return EINVAL; // uvcvideo lists only the modes the camera has
		std::snprintf(reinterpret_cast<char *>(m->name), sizeof(m->name), "%s",
			      m->index == V4L2_EXPOSURE_MANUAL ? "Manual Mode" : "Aperture Priority Mode");
		return 0;
	}
	case VIDIOC_G_EXT_CTRLS:
	case VIDIOC_S_EXT_CTRLS:
	case VIDIOC_TRY_EXT_CTRLS: {
		auto *e = static_cast<v4l2_ext_controls *>(arg);
		for (uint32_t k = 0; k < e->count; ++k) {
			v4l2_ext_control &c = e->controls[k];
			const auto it = std::find_if(ctrls().begin(), ctrls().end(), [&](const Ctrl &x) { return x.id == c.id; });
			if (it == ctrls().end()) {
				e->error_idx = k;
				return EINVAL;
			}
			if (request == VIDIOC_G_EXT_CTRLS) {
				c.value = controls_[c.id];
				continue;
			}
			if (c.value < it->min || c.value > it->max) {
				e->error_idx = k;
				return ERANGE;
			}
			if (request == VIDIOC_S_EXT_CTRLS)
				controls_[c.id] = c.value;
		}
		return 0;
	}
	case VIDIOC_REQBUFS: {
		auto *r = static_cast<v4l2_requestbuffers *>(arg);
		if (r->type != V4L2_BUF_TYPE_VIDEO_CAPTURE ||
		    (r->memory != V4L2_MEMORY_MMAP && r->memory != V4L2_MEMORY_DMABUF))
			return EINVAL;
		if (streaming_)
			return EBUSY;
		for (auto &b : buffers_)
			if (b.dmabuf >= 0)
				raw(SYS_close, b.dmabuf);
		buffers_.clear();
		queueOrder_.clear();
		doneOrder_.clear();
		r->count = std::min(r->count, kMaxBuffers);
		memory_ = r->memory;
		buffers_.resize(r->count);
		if (r->memory == V4L2_MEMORY_MMAP)
			for (auto &b : buffers_) {
				b.dmabuf = int(raw(SYS_memfd_create, long("uvc-buffer"), MFD_CLOEXEC));
				raw(SYS_ftruncate, b.dmabuf, long(width * height * 2));
			}
		r->capabilities = V4L2_BUF_CAP_SUPPORTS_MMAP | V4L2_BUF_CAP_SUPPORTS_DMABUF;
		return 0;
	}
	case VIDIOC_QUERYBUF:
	case VIDIOC_QBUF:
	case VIDIOC_DQBUF: {
		auto *b = static_cast<v4l2_buffer *>(arg);
		if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE)
			return EINVAL;
		if (request != VIDIOC_QUERYBUF && b->memory != memory_)
			return EINVAL; // QUERYBUF takes the memory of the last REQBUFS, and says it
		b->memory = memory_;
		if (request == VIDIOC_DQBUF) {
			if (doneOrder_.empty())
				return EAGAIN;
			char one;
			(void)!raw(SYS_read, videoFds_.front(), long(&one), 1);
			const int index = doneOrder_.front();
			doneOrder_.erase(doneOrder_.begin());
			Buffer &x = buffers_[size_t(index)];
			x.done = false;
			b->index = uint32_t(index);
			b->bytesused = x.bytesused;
			b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_SOE |
				   (x.error ? V4L2_BUF_FLAG_ERROR : 0);
			b->field = V4L2_FIELD_NONE;
			b->timestamp.tv_sec = x.timestampNs / 1'000'000'000;
			b->timestamp.tv_usec = x.timestampNs % 1'000'000'000 / 1000;
			b->sequence = x.sequence;
			b->length = width * height * 2;
			if (memory_ == V4L2_MEMORY_DMABUF)
				b->m.fd = x.queuedFd;
			return 0;
		}
		if (b->index >= buffers_.size())
			return EINVAL;
		Buffer &x = buffers_[b->index];
		if (request == VIDIOC_QUERYBUF) {
			b->length = width * height * 2;
			b->m.offset = b->index * 0x100000;
			b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | (x.queued ? V4L2_BUF_FLAG_QUEUED : 0);
			return 0;
		}
		if (x.queued || x.done)
			return EINVAL; // already queued
		if (memory_ == V4L2_MEMORY_DMABUF) {
			struct stat st{};
			if (b->m.fd < 0 || raw(SYS_fstat, b->m.fd, long(&st)) < 0)
				return EINVAL;
			if (uint64_t(st.st_size) < uint64_t(width) * height * 2)
				return EINVAL; // the dmabuf is too small for the format
			x.queuedFd = b->m.fd;
		}
		x.queued = true;
		queueOrder_.push_back(int(b->index));
		b->flags |= V4L2_BUF_FLAG_QUEUED;
		return 0;
	}
	case VIDIOC_EXPBUF: {
		auto *e = static_cast<v4l2_exportbuffer *>(arg);
		if (memory_ != V4L2_MEMORY_MMAP || e->index >= buffers_.size() || e->plane != 0)
			return EINVAL;
		e->fd = int(raw(SYS_fcntl, buffers_[e->index].dmabuf, F_DUPFD_CLOEXEC, 0));
		return e->fd < 0 ? EMFILE : 0;
	}
	case VIDIOC_STREAMON:
		if (buffers_.empty())
			return EINVAL;
		if (!streaming_) {
			streaming_ = true;
			sequence_ = 0; // uvcvideo counts from 0 again
			nextFrameNs_ = nowNs() + int64_t(1e9 / fps);
		}
		return 0;
	case VIDIOC_STREAMOFF: {
		streaming_ = false;
		/* Every buffer back to the application, dequeued or not (vb2_streamoff). */
		for (auto &x : buffers_)
			x.queued = x.done = false;
		queueOrder_.clear();
		char drain[64];
		while (!doneOrder_.empty()) {
			doneOrder_.pop_back();
			(void)!raw(SYS_read, videoFds_.front(), long(drain), 1);
		}
		return 0;
	}
	default: {
		char b[32];
		std::snprintf(b, sizeof(b), "video 0x%lx", request);
		unknown_.push_back(b);
		return ENOTTY;
	}
	}
}

} // namespace relicscan::drivers::test

using relicscan::drivers::test::FakeUvcUapi;

/* libudev, as libcamera's device enumerator uses it: two devices, the media controller and the
 * video node; a monitor that never reports anything (its fd a pipe nobody writes). */
extern "C" {

struct udev {
	int refs;
};
struct udev_monitor {
	int fds[2];
};
struct udev_list_entry {
	std::string name;
	udev_list_entry *next;
};
struct udev_enumerate {
	std::vector<udev_list_entry *> entries;
};
struct udev_device {
	std::string syspath, subsystem, devnode;
	dev_t devnum;
};

namespace {

const std::string kMediaSys = "/sys/devices/pci0000:00/0000:00:14.0/usb1/1-2/1-2:1.0/media0";
const std::string kVideoSys = "/sys/devices/pci0000:00/0000:00:14.0/usb1/1-2/1-2:1.0/video4linux/video0";

udev_device *deviceOf(const std::string &syspath)
{
	if (syspath == kMediaSys)
		return new udev_device{kMediaSys, "media", "/dev/media0", makedev(237, 0)};
	if (syspath == kVideoSys)
		return new udev_device{kVideoSys, "video4linux", "/dev/video0", makedev(81, 0)};
	return nullptr;
}

} // namespace

udev *udev_new(void)
{
	return new udev{1};
}
udev *udev_unref(udev *u)
{
	delete u;
	return nullptr;
}
udev_monitor *udev_monitor_new_from_netlink(udev *, const char *)
{
	auto *m = new udev_monitor{};
	if (relicscanRawSyscall(SYS_pipe2, long(m->fds), O_CLOEXEC | O_NONBLOCK, 0, 0, 0, 0) < 0) {
		delete m;
		return nullptr;
	}
	return m;
}
int udev_monitor_filter_add_match_subsystem_devtype(udev_monitor *, const char *, const char *)
{
	return 0;
}
int udev_monitor_enable_receiving(udev_monitor *)
{
	return 0;
}
int udev_monitor_get_fd(udev_monitor *m)
{
	return m->fds[0];
}
udev_device *udev_monitor_receive_device(udev_monitor *)
{
	return nullptr;
}
udev_monitor *udev_monitor_unref(udev_monitor *m)
{
	if (m) {
		relicscanRawSyscall(SYS_close, m->fds[0], 0, 0, 0, 0, 0);
		relicscanRawSyscall(SYS_close, m->fds[1], 0, 0, 0, 0, 0);
	}
	delete m;
	return nullptr;
}
udev_enumerate *udev_enumerate_new(udev *)
{
	return new udev_enumerate{};
}
int udev_enumerate_add_match_subsystem(udev_enumerate *, const char *)
{
	return 0;
}
int udev_enumerate_add_match_is_initialized(udev_enumerate *)
{
	return 0;
}
int udev_enumerate_scan_devices(udev_enumerate *e)
{
	FakeUvcUapi::instance(); // the camera is plugged in from the start
	auto *video = new udev_list_entry{kVideoSys, nullptr};
	auto *media = new udev_list_entry{kMediaSys, video};
	e->entries = {media, video};
	return 0;
}
udev_list_entry *udev_enumerate_get_list_entry(udev_enumerate *e)
{
	return e->entries.empty() ? nullptr : e->entries.front();
}
udev_enumerate *udev_enumerate_unref(udev_enumerate *e)
{
	if (e)
		for (auto *x : e->entries)
			delete x;
	delete e;
	return nullptr;
}
udev_list_entry *udev_list_entry_get_next(udev_list_entry *e)
{
	return e->next;
}
const char *udev_list_entry_get_name(udev_list_entry *e)
{
	return e->name.c_str();
}
udev_device *udev_device_new_from_syspath(udev *, const char *syspath)
{
	return syspath ? deviceOf(syspath) : nullptr;
}
udev_device *udev_device_new_from_devnum(udev *, char type, dev_t devnum)
{
	if (type != 'c')
		return nullptr;
	if (devnum == makedev(237, 0))
		return deviceOf(kMediaSys);
	if (devnum == makedev(81, 0))
		return deviceOf(kVideoSys);
	return nullptr;
}
const char *udev_device_get_subsystem(udev_device *d)
{
	return d->subsystem.c_str();
}
const char *udev_device_get_devnode(udev_device *d)
{
	return d->devnode.c_str();
}
dev_t udev_device_get_devnum(udev_device *d)
{
	return d->devnum;
}
const char *udev_device_get_action(udev_device *)
{
	return nullptr;
}
udev_device *udev_device_unref(udev_device *d)
{
	delete d;
	return nullptr;
}

/* The shim's side. */
int relicscanFakeUvcOpen(const char *path, int *ret)
{
	return FakeUvcUapi::instance().open(path, *ret);
}
int relicscanFakeUvcClose(int fd, int *ret)
{
	return FakeUvcUapi::instance().close(fd, *ret);
}
int relicscanFakeUvcIoctl(int fd, unsigned long request, void *arg, int *ret)
{
	return FakeUvcUapi::instance().ioctl(fd, request, arg, *ret);
}
int relicscanFakeUvcStat(const char *path, void *st, int *ret)
{
	return FakeUvcUapi::instance().stat(path, st, *ret);
}
int relicscanFakeUvcRealpath(const char *path, char *resolved, char **ret)
{
	return FakeUvcUapi::instance().realpath(path, resolved, *ret);
}
int relicscanFakeUvcLockf(int fd, int *ret)
{
	return FakeUvcUapi::instance().lockf(fd, *ret);
}
}

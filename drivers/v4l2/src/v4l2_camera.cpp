#include "relicscan/drivers/v4l2/v4l2_camera.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <poll.h>

#include <linux/videodev2.h>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/v4l2/pixel_convert.h"
#include "relicscan/drivers/v4l2/v4l2_probe.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("v4l2");
	return l;
}

std::string cString(const uint8_t *s, size_t n)
{
	return std::string(reinterpret_cast<const char *>(s), strnlen(reinterpret_cast<const char *>(s), n));
}

bool compressed(uint32_t fourcc)
{
	return fourcc == V4L2_PIX_FMT_MJPEG || fourcc == V4L2_PIX_FMT_JPEG;
}

/* Bytes of one image of an uncompressed format, from the negotiated line length. */
size_t imageBytes(uint32_t fourcc, uint32_t bpl, uint32_t height)
{
	if (fourcc == V4L2_PIX_FMT_NV12)
		return size_t(bpl) * height + size_t(bpl) * ((height + 1) / 2);
	return size_t(bpl) * height;
}

uint32_t minBytesPerLine(uint32_t fourcc, uint32_t width)
{
	switch (fourcc) {
	case V4L2_PIX_FMT_Y16:
	case V4L2_PIX_FMT_YUYV:
	case V4L2_PIX_FMT_UYVY:
		return 2 * width;
	case V4L2_PIX_FMT_RGB24:
	case V4L2_PIX_FMT_BGR24:
		return 3 * width;
	default:
		return width;
	}
}

} // namespace

V4l2Camera::V4l2Camera(std::string path, unsigned bufferCount, std::unique_ptr<V4l2Io> io)
	: path_(std::move(path)), wantBuffers_(std::max(3u, bufferCount)), io_(std::move(io))
{
}

V4l2Camera::~V4l2Camera()
{
	close();
}

std::string V4l2Camera::description() const
{
	std::string d = "v4l2:" + path_;
	if (!driver_.empty())
		d += " (" + driver_ + ", " + card_ + ")";
	if (choice_.fourcc)
		d += " " + fourccName(choice_.fourcc) + " " + std::to_string(choice_.width) + "x" +
		     std::to_string(choice_.height);
	return d;
}

int V4l2Camera::gone(const char *what)
{
	return fail(-ENODEV, path_ + ": device gone during " + what + " (unplugged, or its driver reset)");
}

int V4l2Camera::doOpen(const CameraFormat &requested, CameraFormat &granted)
{
	int fd = io_->open(path_);
	if (fd < 0)
		return fail(fd, path_ + ": " + errorName(fd) +
					(fd == -EACCES ? " (is the user in the video group?)" : ""));
	fd_ = fd;
	auto bail = [&](int ret, std::string why) {
		unmapAll();
		io_->close(fd_);
		fd_ = -1;
		return fail(ret, std::move(why));
	};

	v4l2_capability cap{};
	if (int ret = io_->ioctl(fd_, VIDIOC_QUERYCAP, &cap); ret < 0)
		return bail(ret == -ENOTTY ? -ENOTSUP : ret, path_ + ": not a V4L2 device (" + errorName(ret) + ")");
	driver_ = cString(cap.driver, sizeof(cap.driver));
	card_ = cString(cap.card, sizeof(cap.card));
	const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
	if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
		return bail(-ENOTSUP, path_ + " (" + card_ +
					      "): not a single-planar capture node (a metadata or output node? "
					      "try the other /dev/video*)");
	if (!(caps & V4L2_CAP_STREAMING))
		return bail(-ENOTSUP, path_ + ": no streaming I/O");

	std::vector<V4l2SizeOption> options;
	if (int ret = enumerateV4l2Formats(*io_, fd_, requested, options); ret < 0)
		return bail(ret, path_ + ": enumerating formats: " + errorName(ret));
	auto choice = chooseV4l2Format(options, requested);
	if (!choice)
		return bail(choice.error(), path_ + ": " + choice.message());
	choice_ = *choice;

	v4l2_format fmt{};
	fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
	fmt.fmt.pix.width = choice_.width;
	fmt.fmt.pix.height = choice_.height;
	fmt.fmt.pix.pixelformat = choice_.fourcc;
	fmt.fmt.pix.field = V4L2_FIELD_NONE;
	if (int ret = io_->ioctl(fd_, VIDIOC_S_FMT, &fmt); ret < 0)
		return bail(ret, path_ + ": VIDIOC_S_FMT " + fourccName(choice_.fourcc) + ": " +
					 errorName(ret) + (ret == -EBUSY ? " (in use by another program)" : ""));
	if (fmt.fmt.pix.pixelformat != choice_.fourcc)
		return bail(-EINVAL, path_ + ": asked " + fourccName(choice_.fourcc) + ", the driver set " +
					     fourccName(fmt.fmt.pix.pixelformat));
	choice_.width = fmt.fmt.pix.width;
	choice_.height = fmt.fmt.pix.height;
	bytesPerLine_ = std::max(fmt.fmt.pix.bytesperline, minBytesPerLine(choice_.fourcc, choice_.width));
	sizeImage_ = fmt.fmt.pix.sizeimage;

	frameIntervalNs_ = 0;
	double fps = 0.0;
	auto useInterval = [&](const v4l2_fract &f) {
		fps = double(f.denominator) / f.numerator;
		frameIntervalNs_ = int64_t(std::llround(1e9 * f.numerator / f.denominator));
	};
	if (choice_.fps > 0.0) {
		v4l2_streamparm parm{};
		parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
		parm.parm.capture.timeperframe.numerator = 1000;
		parm.parm.capture.timeperframe.denominator = uint32_t(std::lround(choice_.fps * 1000.0));
		int ret = io_->ioctl(fd_, VIDIOC_S_PARM, &parm);
		if (ret == 0 && parm.parm.capture.timeperframe.denominator && parm.parm.capture.timeperframe.numerator)
			useInterval(parm.parm.capture.timeperframe);
		else if (ret < 0)
			logger()->warn("{}: VIDIOC_S_PARM: {} (keeping the device's rate)", path_, errorName(ret));
	}
	if (frameIntervalNs_ == 0) {
		v4l2_streamparm parm{};
		parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
		if (io_->ioctl(fd_, VIDIOC_G_PARM, &parm) == 0 && parm.parm.capture.timeperframe.denominator &&
		    parm.parm.capture.timeperframe.numerator)
			useInterval(parm.parm.capture.timeperframe);
		else
			useInterval({1, 5}); // unknown: assume a slow 5 fps, the safe side
	}

	v4l2_requestbuffers req{};
	req.count = wantBuffers_;
	req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
	req.memory = V4L2_MEMORY_MMAP;
	if (int ret = io_->ioctl(fd_, VIDIOC_REQBUFS, &req); ret < 0)
		return bail(ret, path_ + ": VIDIOC_REQBUFS: " + errorName(ret));
	if (req.count < 3)
		return bail(-ENOMEM, path_ + ": the driver gave " + std::to_string(req.count) +
					     " buffers, at least 3 are needed");
	for (uint32_t i = 0; i < req.count; ++i) {
		v4l2_buffer b{};
		b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
		b.memory = V4L2_MEMORY_MMAP;
		b.index = i;
		if (int ret = io_->ioctl(fd_, VIDIOC_QUERYBUF, &b); ret < 0)
			return bail(ret, path_ + ": VIDIOC_QUERYBUF: " + errorName(ret));
		Buffer buf;
		buf.length = b.length;
		if (int ret = io_->mmap(fd_, b.length, b.m.offset, buf.address); ret < 0)
			return bail(ret, path_ + ": mmap buffer " + std::to_string(i) + ": " + errorName(ret));
		buffers_.push_back(buf);
	}

	output_ = requested.format;
	granted.width = choice_.width;
	granted.height = choice_.height;
	granted.format = output_;
	granted.fps = fps;
	staleDropped_ = corruptDropped_ = 0;
	logger()->info("{}: {} {}x{} at {:.2f} fps, {} buffers -> {}", path_, fourccName(choice_.fourcc),
		       choice_.width, choice_.height, granted.fps, buffers_.size(), pixelFormatName(output_));
	return 0;
}

int V4l2Camera::setControl(uint32_t id, const char *name, double value, int64_t *applied)
{
	v4l2_queryctrl q{};
	q.id = id;
	int ret = io_->ioctl(fd_, VIDIOC_QUERYCTRL, &q);
	if (ret == -EINVAL || (ret == 0 && (q.flags & V4L2_CTRL_FLAG_DISABLED)))
		return fail(-ENOTSUP, path_ + ": no " + name + " control");
	if (ret == -ENODEV)
		return gone("a control");
	if (ret < 0)
		return fail(ret, path_ + ": query " + name + ": " + errorName(ret));
	if (q.flags & (V4L2_CTRL_FLAG_READ_ONLY | V4L2_CTRL_FLAG_GRABBED))
		return fail(-EBUSY, path_ + ": " + name + " cannot be set now");
	int64_t v = std::llround(value);
	const int64_t lo = q.minimum, hi = q.maximum;
	int64_t clamped = std::clamp(v, lo, hi);
	if (q.step > 1)
		clamped = lo + (clamped - lo + q.step / 2) / q.step * q.step;
	clamped = std::min(clamped, hi);
	if (clamped != v)
		logger()->warn("{}: {} {} out of range [{}, {}], set {}", path_, name, v, lo, hi, clamped);
	v4l2_control c{};
	c.id = id;
	c.value = int32_t(clamped);
	ret = io_->ioctl(fd_, VIDIOC_S_CTRL, &c);
	if (ret == -ENODEV)
		return gone("a control");
	if (ret < 0)
		return fail(ret, path_ + ": set " + name + " " + std::to_string(clamped) + ": " + errorName(ret));
	/* S_CTRL returns the value the driver set: drivers clamp and round to steps of their own. */
	if (c.value != int32_t(clamped))
		logger()->info("{}: {} {} asked, the driver set {}", path_, name, clamped, c.value);
	if (applied)
		*applied = c.value;
	return 0;
}

void V4l2Camera::noteExposure(int64_t exposureNs)
{
	if (exposureNs == exposureNs_ && !exposureHistory_.empty())
		return;
	exposureNs_ = exposureNs;
	if (exposureHistory_.size() == kExposureHistory)
		exposureHistory_.erase(exposureHistory_.begin());
	exposureHistory_.push_back({io_->nowNs(), exposureNs});
}

int64_t V4l2Camera::exposureStartOf(int64_t ts, int64_t readoutNs) const
{
	auto startWith = [&](int64_t exposureNs) { return ts - readoutNs - (exposureNs > 0 ? exposureNs : frameIntervalNs_); };
	if (exposureHistory_.empty())
		return startWith(exposureNs_);
	/* Each exposure whose span [since, next change) holds the start it gives could be the one
	 * the frame had; the earliest such start is the safe one. None (a clock step): the earliest
	 * start any gives. The oldest kept is taken as in force before its time too. */
	int64_t plausible = INT64_MAX, earliest = INT64_MAX;
	for (size_t i = 0; i < exposureHistory_.size(); ++i) {
		const int64_t start = startWith(exposureHistory_[i].exposureNs);
		const int64_t since = i == 0 ? INT64_MIN : exposureHistory_[i].sinceNs;
		const int64_t until = i + 1 < exposureHistory_.size() ? exposureHistory_[i + 1].sinceNs : INT64_MAX;
		earliest = std::min(earliest, start);
		if (start >= since && start < until)
			plausible = std::min(plausible, start);
	}
	return plausible != INT64_MAX ? plausible : earliest;
}

int V4l2Camera::doSetControls(const CameraControls &controls)
{
	if (controls.exposureUs) {
		if (int ret = setControl(V4L2_CID_EXPOSURE_AUTO, "auto exposure", V4L2_EXPOSURE_MANUAL); ret < 0)
			return ret;
		/* V4L2_CID_EXPOSURE_ABSOLUTE is in units of 100 us. */
		int64_t applied = 0;
		if (int ret = setControl(V4L2_CID_EXPOSURE_ABSOLUTE, "exposure", *controls.exposureUs / 100.0,
					 &applied);
		    ret < 0)
			return ret;
		noteExposure(applied * 100 * kNsPerUs);
	} else if (controls.autoExposure) {
		if (*controls.autoExposure) {
			/* UVC cameras mostly know aperture priority only; others full auto. */
			int ret = setControl(V4L2_CID_EXPOSURE_AUTO, "auto exposure",
					     V4L2_EXPOSURE_APERTURE_PRIORITY);
			if (ret < 0 && ret != -ENODEV)
				ret = setControl(V4L2_CID_EXPOSURE_AUTO, "auto exposure", V4L2_EXPOSURE_AUTO);
			if (ret < 0)
				return ret;
			noteExposure(0);
		} else if (int ret = setControl(V4L2_CID_EXPOSURE_AUTO, "auto exposure", V4L2_EXPOSURE_MANUAL);
			   ret < 0) {
			return ret;
		}
	}
	if (controls.analogueGain) {
		/* Gain controls have no unit: the default is taken as unity (as on UVC and most
		 * sensors), so gain 2.0 writes twice the default. */
		uint32_t id = V4L2_CID_ANALOGUE_GAIN;
		v4l2_queryctrl q{};
		q.id = id;
		if (io_->ioctl(fd_, VIDIOC_QUERYCTRL, &q) < 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED)) {
			id = V4L2_CID_GAIN;
			q = {};
			q.id = id;
			if (io_->ioctl(fd_, VIDIOC_QUERYCTRL, &q) < 0)
				return fail(-ENOTSUP, path_ + ": no gain control");
		}
		const double unity = q.default_value > 0 ? q.default_value : std::max(1, q.minimum);
		if (int ret = setControl(id, "gain", unity * *controls.analogueGain); ret < 0)
			return ret;
	}
	if (controls.whiteBalanceK) {
		if (int ret = setControl(V4L2_CID_AUTO_WHITE_BALANCE, "auto white balance", 0); ret < 0)
			return ret;
		if (int ret = setControl(V4L2_CID_WHITE_BALANCE_TEMPERATURE, "white balance temperature",
					 *controls.whiteBalanceK);
		    ret < 0)
			return ret;
	}
	return 0;
}

CameraControls V4l2Camera::doReadControls() const
{
	/* From the driver (G_CTRL): what it set, in the units setControls() takes. */
	CameraControls c;
	auto get = [&](uint32_t id, int32_t &value, v4l2_queryctrl *info = nullptr) {
		v4l2_queryctrl q{};
		q.id = id;
		if (io_->ioctl(fd_, VIDIOC_QUERYCTRL, &q) < 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED))
			return false;
		v4l2_control v{};
		v.id = id;
		if (io_->ioctl(fd_, VIDIOC_G_CTRL, &v) < 0)
			return false;
		value = v.value;
		if (info)
			*info = q;
		return true;
	};
	int32_t v = 0;
	if (get(V4L2_CID_EXPOSURE_AUTO, v)) {
		c.autoExposure = v != V4L2_EXPOSURE_MANUAL;
		if (v == V4L2_EXPOSURE_MANUAL && get(V4L2_CID_EXPOSURE_ABSOLUTE, v))
			c.exposureUs = double(v) * 100.0;
	}
	v4l2_queryctrl q{};
	if (get(V4L2_CID_ANALOGUE_GAIN, v, &q) || get(V4L2_CID_GAIN, v, &q)) {
		const double unity = q.default_value > 0 ? q.default_value : std::max(1, q.minimum);
		c.analogueGain = double(v) / unity;
	}
	if (get(V4L2_CID_AUTO_WHITE_BALANCE, v) && v == 0 && get(V4L2_CID_WHITE_BALANCE_TEMPERATURE, v))
		c.whiteBalanceK = double(v);
	return c;
}

int V4l2Camera::queue(uint32_t index)
{
	v4l2_buffer b{};
	b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
	b.memory = V4L2_MEMORY_MMAP;
	b.index = index;
	int ret = io_->ioctl(fd_, VIDIOC_QBUF, &b);
	if (ret == -ENODEV)
		return gone("queueing a buffer");
	if (ret < 0)
		return fail(ret, path_ + ": VIDIOC_QBUF: " + errorName(ret));
	return 0;
}

int V4l2Camera::doStart()
{
	int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
	/* A failed start leaves the queued buffers queued (vb2 gives them back as QUEUED): STREAMOFF
	 * takes them all back, so that a retry can queue them again. */
	auto unwind = [&] { io_->ioctl(fd_, VIDIOC_STREAMOFF, &type); };
	for (uint32_t i = 0; i < buffers_.size(); ++i)
		if (int ret = queue(i); ret < 0) {
			unwind();
			return ret;
		}
	int ret = io_->ioctl(fd_, VIDIOC_STREAMON, &type);
	if (ret == -ENODEV)
		return gone("stream on");
	if (ret < 0) {
		unwind();
		return fail(ret, path_ + ": VIDIOC_STREAMON: " + errorName(ret) +
					 (ret == -ENOSPC ? " (USB bandwidth: try MJPEG, a lower rate or another USB port)" : ""));
	}
	return 0;
}

int V4l2Camera::doStop()
{
	int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
	int ret = io_->ioctl(fd_, VIDIOC_STREAMOFF, &type); // also dequeues every buffer
	if (ret < 0 && ret != -ENODEV)
		return fail(ret, path_ + ": VIDIOC_STREAMOFF: " + errorName(ret));
	return 0;
}

void V4l2Camera::unmapAll()
{
	for (auto &b : buffers_)
		if (b.address)
			io_->munmap(b.address, b.length);
	buffers_.clear();
}

void V4l2Camera::doClose()
{
	if (fd_ < 0)
		return;
	unmapAll();
	v4l2_requestbuffers req{};
	req.count = 0;
	req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
	req.memory = V4L2_MEMORY_MMAP;
	io_->ioctl(fd_, VIDIOC_REQBUFS, &req);
	io_->close(fd_);
	fd_ = -1;
}

int V4l2Camera::doGrab(int64_t notBeforeNs, int64_t deadlineNs, Frame &frame)
{
	const uint64_t staleBefore = staleDropped_;
	for (;;) {
		const int64_t now = io_->nowNs();
		if (now >= deadlineNs)
			return fail(-ETIMEDOUT, path_ + ": no fresh frame in time (" +
							std::to_string(staleDropped_ - staleBefore) +
							" stale dropped)");
		const int timeoutMs = int(std::min<int64_t>((deadlineNs - now + kNsPerMs - 1) / kNsPerMs, 60'000));
		short revents = 0;
		int ret = io_->poll(fd_, POLLIN, timeoutMs, revents);
		if (ret < 0)
			return fail(ret, path_ + ": poll: " + errorName(ret));
		if (ret == 0)
			continue;

		v4l2_buffer b{};
		b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
		b.memory = V4L2_MEMORY_MMAP;
		ret = io_->ioctl(fd_, VIDIOC_DQBUF, &b);
		if (ret == -EAGAIN)
			continue;
		if (ret == -ENODEV || (ret == -EIO && (revents & (POLLERR | POLLHUP))))
			return gone("capture");
		if (ret < 0)
			return fail(ret, path_ + ": VIDIOC_DQBUF: " + errorName(ret));
		if (b.index >= buffers_.size())
			return fail(-EIO, path_ + ": the driver returned buffer " + std::to_string(b.index));

		const bool uncompressed = !compressed(choice_.fourcc);
		if ((b.flags & V4L2_BUF_FLAG_ERROR) || b.bytesused == 0 ||
		    (uncompressed && b.bytesused < imageBytes(choice_.fourcc, bytesPerLine_, choice_.height))) {
			++corruptDropped_;
			if (int q = queue(b.index); q < 0)
				return q;
			continue;
		}

		int64_t ts;
		if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC)
			ts = int64_t(b.timestamp.tv_sec) * kNsPerS + int64_t(b.timestamp.tv_usec) * kNsPerUs;
		else
			ts = io_->nowNs(); // no usable timestamp: the dequeue time, treated as end of frame
		/* Start of the first row's exposure (every other row of a rolling shutter starts later).
		 * SOE is the start of the frame's readout (uvcvideo: its first USB packet), which comes
		 * after the first row's exposure: less the exposure (unknown in auto: at most a frame
		 * interval). EOF: less the readout (at most a frame interval) and the exposure. */
		const bool soe = (b.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE &&
				 (b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
		const int64_t exposureStart = exposureStartOf(ts, soe ? 0 : frameIntervalNs_);

		if (exposureStart < notBeforeNs) {
			++staleDropped_;
			if (int q = queue(b.index); q < 0)
				return q;
			continue;
		}

		frame.allocate(choice_.width, choice_.height, output_);
		const auto *data = static_cast<const uint8_t *>(buffers_[b.index].address);
		ret = convertV4l2Image(choice_.fourcc, data, std::min<size_t>(b.bytesused, buffers_[b.index].length),
				       bytesPerLine_, frame);
		if (int q = queue(b.index); q < 0)
			return q;
		if (ret == -EBADMSG || ret == -EINVAL) {
			++corruptDropped_;
			continue;
		}
		if (ret < 0)
			return fail(ret, path_ + ": converting " + fourccName(choice_.fourcc) + ": " + errorName(ret));
		frame.sequence = b.sequence;
		frame.timestampNs = exposureStart;
		return 0;
	}
}

} // namespace relicscan::drivers

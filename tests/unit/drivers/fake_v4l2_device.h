#pragma once

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <chrono>
#include <deque>
#include <functional>
#include <thread>
#include <map>
#include <poll.h>
#include <string>
#include <vector>

#include <linux/videodev2.h>

#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/v4l2/v4l2_io.h"

namespace relicscan::drivers::test {

/* A frame the fake driver will fill into the next queued buffer. */
struct FakeFrame {
	int64_t timestampNs = 0;
	uint32_t sequence = 0;
	std::vector<uint8_t> data;
	bool error = false;      // V4L2_BUF_FLAG_ERROR
	int dequeueErrno = 0;    // DQBUF fails with this instead (ENODEV: unplugged)
	int64_t bytesused = -1;  // -1: data.size()
};

struct FakeFormat {
	uint32_t fourcc = V4L2_PIX_FMT_YUYV;
	std::vector<std::pair<uint32_t, uint32_t>> sizes;
	std::vector<double> fps;
};

struct FakeControl {
	v4l2_queryctrl info{};
	int32_t value = 0;
	int32_t roundTo = 0; // the step the driver really rounds to (0: info.step)
	std::vector<int32_t> writes;
};

/* When a live frame's rows were exposed: row r from row0StartNs + r * lineNs for exposureNs. */
struct FakeRollingShutter {
	int64_t row0StartNs = 0;
	int64_t lineNs = 0;
	int64_t exposureNs = 0;
	uint32_t rows = 0;
};

/*
 * A scripted V4L2 capture driver behind the V4l2Io seam: formats, sizes, rates and controls to
 * enumerate; S_FMT/S_PARM recorded; REQBUFS/QUERYBUF/mmap over vectors; QBUF/DQBUF with real
 * queue semantics; frames delivered in script order with their timestamps. Its clock runs from
 * the real monotonic time and jumps on poll timeouts, so timeouts take no real time.
 */
class FakeV4l2Device : public V4l2Io
{
public:
	uint32_t capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
	std::string card = "Fake Cam";
	std::vector<FakeFormat> formats;
	std::map<uint32_t, FakeControl> controls;
	uint32_t maxBuffers = 8;
	uint32_t linePadding = 0; // bytes added to each line (bytesperline > width * bpp)
	uint32_t tsSource = V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
	int openErrno = 0;
	bool supportsParm = true;
	std::deque<FakeFrame> frames;
	std::vector<std::string> devices = {"/dev/video0"};
	int streamOnErrno = 0;    // the next streamOnFailures STREAMONs fail with it (ENOSPC: USB bandwidth)
	int streamOnFailures = 0;
	bool enumFrameSizes = true; // false: ENUM_FRAMESIZES is ENOTTY (TRY_FMT/G_FMT still work)

	/*
	 * Live mode: frames are made at the frame rate in real time, not taken from `frames`. Frame k
	 * starts exposing its first row at liveStartNs + k / fps, each next row lineNs later (rolling
	 * shutter), for the exposure the EXPOSURE_ABSOLUTE control says (100 us units); it is ready
	 * when its last row is read out, and stamped like uvcvideo: SOE = when the first row is
	 * read out (its exposure's end), EOF = ready. A frame with no queued buffer is lost. render
	 * fills the pixels from the rows' timing (the test's scene). poll sleeps for real.
	 */
	bool live = false;
	double liveFps = 100.0;
	int64_t liveStartNs = 0;
	int64_t lineNs = 10'000;
	std::function<void(const FakeRollingShutter &, std::vector<uint8_t> &)> render;

	/* What the driver saw. */
	v4l2_pix_format setFormat{};
	v4l2_fract setInterval{};
	std::vector<uint32_t> dequeued; // buffer indices in order
	int qbufCount = 0;
	int streamOns = 0;
	int streamOffs = 0;
	int opens = 0;
	int closes = 0;
	int maps = 0;
	int unmaps = 0;
	bool streaming = false;

	void addControl(uint32_t id, const char *name, int32_t min, int32_t max, int32_t step, int32_t def,
			uint32_t type = V4L2_CTRL_TYPE_INTEGER)
	{
		FakeControl c;
		c.info.id = id;
		std::snprintf(reinterpret_cast<char *>(c.info.name), sizeof(c.info.name), "%s", name);
		c.info.minimum = min;
		c.info.maximum = max;
		c.info.step = step;
		c.info.default_value = def;
		c.info.type = type;
		c.value = def;
		controls[id] = c;
	}

	int open(const std::string &) override
	{
		if (openErrno)
			return -openErrno;
		++opens;
		return 7;
	}
	void close(int) override { ++closes; }
	int64_t nowNs() override { return monotonicNowNs() + offset_; }
	void advance(int64_t ns) { offset_ += ns; }
	std::vector<std::string> listDevices() override { return devices; }

	int mmap(int, size_t length, int64_t offset, void *&address) override
	{
		const size_t index = size_t(offset / kPage);
		if (index >= buffers_.size() || length > buffers_[index].size())
			return -EINVAL;
		address = buffers_[index].data();
		++maps;
		return 0;
	}
	void munmap(void *, size_t) override { ++unmaps; }

	int poll(int, short, int timeoutMs, short &revents) override
	{
		revents = 0;
		if (live)
			return livePoll(timeoutMs, revents);
		if (streaming && !frames.empty() && (!queued_.empty() || frames.front().dequeueErrno)) {
			revents = frames.front().dequeueErrno ? short(POLLERR) : short(POLLIN);
			return 1;
		}
		offset_ += int64_t(std::max(timeoutMs, 1)) * kNsPerMs;
		return 0;
	}

	int ioctl(int, unsigned long request, void *arg) override
	{
		switch (request) {
		case VIDIOC_QUERYCAP: {
			auto *cap = static_cast<v4l2_capability *>(arg);
			*cap = {};
			std::snprintf(reinterpret_cast<char *>(cap->driver), sizeof(cap->driver), "fake");
			std::snprintf(reinterpret_cast<char *>(cap->card), sizeof(cap->card), "%s", card.c_str());
			std::snprintf(reinterpret_cast<char *>(cap->bus_info), sizeof(cap->bus_info), "usb-fake-1");
			cap->capabilities = capabilities | V4L2_CAP_DEVICE_CAPS;
			cap->device_caps = capabilities;
			return 0;
		}
		case VIDIOC_ENUM_FMT: {
			auto *d = static_cast<v4l2_fmtdesc *>(arg);
			if (d->index >= formats.size())
				return -EINVAL;
			d->pixelformat = formats[d->index].fourcc;
			return 0;
		}
		case VIDIOC_ENUM_FRAMESIZES: {
			if (!enumFrameSizes)
				return -ENOTTY;
			auto *s = static_cast<v4l2_frmsizeenum *>(arg);
			const FakeFormat *f = find(s->pixel_format);
			if (!f || s->index >= f->sizes.size())
				return -EINVAL;
			s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
			s->discrete.width = f->sizes[s->index].first;
			s->discrete.height = f->sizes[s->index].second;
			return 0;
		}
		case VIDIOC_ENUM_FRAMEINTERVALS: {
			auto *iv = static_cast<v4l2_frmivalenum *>(arg);
			const FakeFormat *f = find(iv->pixel_format);
			if (!f || iv->index >= f->fps.size())
				return -EINVAL;
			iv->type = V4L2_FRMIVAL_TYPE_DISCRETE;
			iv->discrete.numerator = 1000;
			iv->discrete.denominator = uint32_t(f->fps[iv->index] * 1000 + 0.5);
			return 0;
		}
		case VIDIOC_G_FMT: {
			auto *fmt = static_cast<v4l2_format *>(arg);
			if (setFormat.pixelformat) {
				fmt->fmt.pix = setFormat;
				return 0;
			}
			fmt->fmt.pix.pixelformat = formats.front().fourcc; // the power-on format
			fmt->fmt.pix.width = formats.front().sizes.front().first;
			fmt->fmt.pix.height = formats.front().sizes.front().second;
			return 0;
		}
		case VIDIOC_TRY_FMT:
		case VIDIOC_S_FMT: {
			auto *fmt = static_cast<v4l2_format *>(arg);
			if (request == VIDIOC_S_FMT && (streaming || !buffers_.empty()))
				return -EBUSY;
			const FakeFormat *f = find(fmt->fmt.pix.pixelformat);
			if (!f)
				f = &formats.front(); // drivers substitute a format they have
			auto &p = fmt->fmt.pix;
			p.pixelformat = f->fourcc;
			auto exact = std::find(f->sizes.begin(), f->sizes.end(), std::make_pair(p.width, p.height));
			if (exact == f->sizes.end()) {
				p.width = f->sizes.front().first;
				p.height = f->sizes.front().second;
			}
			p.bytesperline = p.width * bpp(f->fourcc) + linePadding;
			p.sizeimage = f->fourcc == V4L2_PIX_FMT_NV12 ? p.bytesperline * p.height * 3 / 2
				    : f->fourcc == V4L2_PIX_FMT_MJPEG   ? p.width * p.height * 2
									: p.bytesperline * p.height;
			p.field = V4L2_FIELD_NONE;
			if (request == VIDIOC_S_FMT)
				setFormat = p;
			return 0;
		}
		case VIDIOC_S_PARM:
		case VIDIOC_G_PARM: {
			if (!supportsParm)
				return -ENOTTY;
			auto *parm = static_cast<v4l2_streamparm *>(arg);
			if (request == VIDIOC_S_PARM)
				setInterval = parm->parm.capture.timeperframe;
			parm->parm.capture.timeperframe = setInterval.denominator ? setInterval : v4l2_fract{1, 30};
			return 0;
		}
		case VIDIOC_REQBUFS: {
			auto *req = static_cast<v4l2_requestbuffers *>(arg);
			if (req->memory != V4L2_MEMORY_MMAP)
				return -EINVAL;
			if (streaming)
				return -EBUSY;
			req->count = std::min(req->count, maxBuffers);
			buffers_.assign(req->count, std::vector<uint8_t>(setFormat.sizeimage));
			queued_.clear();
			return 0;
		}
		case VIDIOC_QUERYBUF: {
			auto *b = static_cast<v4l2_buffer *>(arg);
			if (b->index >= buffers_.size())
				return -EINVAL;
			b->length = uint32_t(buffers_[b->index].size());
			b->m.offset = b->index * kPage;
			return 0;
		}
		case VIDIOC_QBUF: {
			auto *b = static_cast<v4l2_buffer *>(arg);
			if (b->index >= buffers_.size() ||
			    std::find(queued_.begin(), queued_.end(), b->index) != queued_.end())
				return -EINVAL;
			queued_.push_back(b->index);
			++qbufCount;
			return 0;
		}
		case VIDIOC_DQBUF: {
			auto *b = static_cast<v4l2_buffer *>(arg);
			if (!streaming)
				return -EINVAL;
			if (live) {
				completeLive();
				if (done_.empty())
					return -EAGAIN;
				auto d = done_.front();
				done_.pop_front();
				*b = d;
				return 0;
			}
			if (frames.empty() || (queued_.empty() && !frames.front().dequeueErrno))
				return -EAGAIN;
			FakeFrame fr = frames.front();
			if (fr.dequeueErrno) {
				return -fr.dequeueErrno; // stays: a gone device stays gone
			}
			frames.pop_front();
			const uint32_t index = queued_.front();
			queued_.pop_front();
			auto &mem = buffers_[index];
			const size_t n = std::min(mem.size(), fr.data.size());
			std::memcpy(mem.data(), fr.data.data(), n);
			b->index = index;
			b->bytesused = uint32_t(fr.bytesused >= 0 ? size_t(fr.bytesused) : n);
			b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | tsSource | (fr.error ? V4L2_BUF_FLAG_ERROR : 0);
			b->timestamp.tv_sec = fr.timestampNs / kNsPerS;
			b->timestamp.tv_usec = (fr.timestampNs % kNsPerS) / kNsPerUs;
			b->sequence = fr.sequence;
			dequeued.push_back(index);
			return 0;
		}
		case VIDIOC_STREAMON:
			++streamOns;
			if (streamOnFailures > 0) {
				--streamOnFailures;
				return -streamOnErrno; // the queued buffers stay queued, as vb2 leaves them
			}
			streaming = true;
			if (live) {
				liveStartNs = liveStartNs ? liveStartNs : nowNs();
				nextLive_ = 0;
			}
			return 0;
		case VIDIOC_STREAMOFF:
			++streamOffs;
			streaming = false;
			queued_.clear();
			done_.clear();
			return 0;
		case VIDIOC_QUERYCTRL: {
			auto *q = static_cast<v4l2_queryctrl *>(arg);
			if (q->id & V4L2_CTRL_FLAG_NEXT_CTRL) {
				const uint32_t after = q->id & ~V4L2_CTRL_FLAG_NEXT_CTRL;
				auto it = controls.upper_bound(after);
				if (it == controls.end())
					return -EINVAL;
				*q = it->second.info;
				return 0;
			}
			auto it = controls.find(q->id);
			if (it == controls.end())
				return -EINVAL;
			*q = it->second.info;
			return 0;
		}
		case VIDIOC_S_CTRL:
		case VIDIOC_G_CTRL: {
			auto *c = static_cast<v4l2_control *>(arg);
			auto it = controls.find(c->id);
			if (it == controls.end())
				return -EINVAL;
			if (request == VIDIOC_G_CTRL) {
				c->value = it->second.value;
				return 0;
			}
			/* v4l2-ctrls clamps integers into range and rounds them to the step; a menu
			 * index out of range is EINVAL. The value set is written back. */
			const auto &q = it->second.info;
			if (q.type == V4L2_CTRL_TYPE_MENU && (c->value < q.minimum || c->value > q.maximum))
				return -EINVAL;
			int64_t v = std::clamp<int64_t>(c->value, q.minimum, q.maximum);
			const int64_t step = it->second.roundTo ? it->second.roundTo : std::max(1, q.step);
			v = q.minimum + (v - q.minimum + step / 2) / step * step;
			if (v > q.maximum)
				v -= step;
			c->value = int32_t(v);
			it->second.value = c->value;
			it->second.writes.push_back(c->value);
			if (c->id == V4L2_CID_EXPOSURE_ABSOLUTE)
				exposureChanges_.push_back({nowNs(), int64_t(c->value) * 100'000});
			return 0;
		}
		default:
			return -ENOTTY;
		}
	}

	size_t queuedCount() const { return queued_.size(); }
	size_t bufferCount() const { return buffers_.size(); }

	static uint32_t bpp(uint32_t fourcc)
	{
		switch (fourcc) {
		case V4L2_PIX_FMT_GREY:
		case V4L2_PIX_FMT_NV12:
		case V4L2_PIX_FMT_MJPEG:
			return 1;
		case V4L2_PIX_FMT_RGB24:
		case V4L2_PIX_FMT_BGR24:
			return 3;
		default:
			return 2;
		}
	}

private:
	static constexpr int64_t kPage = 1 << 24;

	const FakeFormat *find(uint32_t fourcc) const
	{
		for (const auto &f : formats)
			if (f.fourcc == fourcc)
				return &f;
		return nullptr;
	}

	/* The exposure a live frame that starts exposing at startNs gets: the control's value in
	 * force then (a sensor latches it at the frame's start: frames in flight keep theirs). */
	int64_t liveExposureNs(int64_t startNs) const
	{
		auto it = controls.find(V4L2_CID_EXPOSURE_ABSOLUTE);
		if (it == controls.end())
			return int64_t(1e9 / liveFps / 2);
		for (auto c = exposureChanges_.rbegin(); c != exposureChanges_.rend(); ++c)
			if (c->first <= startNs)
				return c->second;
		const int32_t before = exposureChanges_.empty() ? it->second.value : it->second.info.default_value;
		return int64_t(before) * 100'000;
	}

	FakeRollingShutter liveTiming(int64_t k) const
	{
		FakeRollingShutter t;
		t.row0StartNs = liveStartNs + int64_t(double(k) * 1e9 / liveFps);
		t.lineNs = lineNs;
		t.exposureNs = liveExposureNs(t.row0StartNs);
		t.rows = setFormat.height;
		return t;
	}
	int64_t liveReadyNs(int64_t k) const
	{
		const auto t = liveTiming(k);
		return t.row0StartNs + t.exposureNs + int64_t(t.rows) * t.lineNs;
	}

	/* Every frame read out by now goes into the next queued buffer (or is lost). */
	void completeLive()
	{
		if (!streaming)
			return;
		const int64_t now = nowNs();
		while (liveReadyNs(nextLive_) <= now) {
			const int64_t k = nextLive_++;
			if (queued_.empty())
				continue; // no buffer: the frame is lost (its sequence number too)
			const uint32_t index = queued_.front();
			queued_.pop_front();
			const auto t = liveTiming(k);
			std::vector<uint8_t> data(buffers_[index].size(), 0);
			if (render)
				render(t, data);
			std::memcpy(buffers_[index].data(), data.data(), data.size());
			v4l2_buffer b{};
			b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
			b.memory = V4L2_MEMORY_MMAP;
			b.index = index;
			b.bytesused = setFormat.sizeimage;
			b.sequence = uint32_t(k);
			const int64_t ts = tsSource == V4L2_BUF_FLAG_TSTAMP_SRC_SOE ? t.row0StartNs + t.exposureNs
										     : liveReadyNs(k);
			b.flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | tsSource;
			b.timestamp.tv_sec = ts / kNsPerS;
			b.timestamp.tv_usec = (ts % kNsPerS) / kNsPerUs;
			done_.push_back(b);
			dequeued.push_back(index);
		}
	}

	int livePoll(int timeoutMs, short &revents)
	{
		completeLive();
		if (!done_.empty()) {
			revents = POLLIN;
			return 1;
		}
		if (!streaming || queued_.empty()) {
			std::this_thread::sleep_for(std::chrono::milliseconds(std::max(timeoutMs, 1)));
			return 0;
		}
		const int64_t until = std::min(liveReadyNs(nextLive_), nowNs() + int64_t(timeoutMs) * kNsPerMs);
		std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(0, until - nowNs())));
		completeLive();
		if (done_.empty())
			return 0;
		revents = POLLIN;
		return 1;
	}

	std::vector<std::vector<uint8_t>> buffers_;
	std::deque<uint32_t> queued_;
	std::deque<v4l2_buffer> done_;
	int64_t nextLive_ = 0;
	int64_t offset_ = 0;
	std::vector<std::pair<int64_t, int64_t>> exposureChanges_; // (when set, exposure ns)
};

} // namespace relicscan::drivers::test

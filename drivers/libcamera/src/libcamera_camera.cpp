#include "relicscan/drivers/libcamera/libcamera_camera.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>

#include <linux/videodev2.h>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/v4l2/pixel_convert.h"
#include "relicscan/drivers/v4l2/v4l2_format.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("libcamera");
	return l;
}

constexpr uint32_t fourcc(char a, char b, char c, char d)
{
	return uint32_t(uint8_t(a)) | (uint32_t(uint8_t(b)) << 8) | (uint32_t(uint8_t(c)) << 16) |
	       (uint32_t(uint8_t(d)) << 24);
}

constexpr int64_t kPlausibleNs = 10 * kNsPerS;

} // namespace

uint32_t lcToV4l2Fourcc(uint32_t drm)
{
	switch (drm) {
	case fourcc('R', '8', ' ', ' '):
		return V4L2_PIX_FMT_GREY;
	case fourcc('R', '1', '6', ' '):
		return V4L2_PIX_FMT_Y16;
	case fourcc('Y', 'U', 'Y', 'V'):
		return V4L2_PIX_FMT_YUYV;
	case fourcc('U', 'Y', 'V', 'Y'):
		return V4L2_PIX_FMT_UYVY;
	case fourcc('N', 'V', '1', '2'):
		return V4L2_PIX_FMT_NV12;
	case fourcc('R', 'G', '2', '4'): // DRM RGB888 is B, G, R in memory
		return V4L2_PIX_FMT_BGR24;
	case fourcc('B', 'G', '2', '4'): // DRM BGR888 is R, G, B in memory
		return V4L2_PIX_FMT_RGB24;
	case fourcc('M', 'J', 'P', 'G'):
		return V4L2_PIX_FMT_MJPEG;
	default:
		return 0;
	}
}

Result<LcCameraInfo> selectLibcameraCamera(const std::vector<LcCameraInfo> &cameras, const std::string &target)
{
	std::string list;
	for (size_t i = 0; i < cameras.size(); ++i)
		list += (list.empty() ? "" : ", ") + std::to_string(i) + ": " + cameras[i].id + " (" +
			cameras[i].model + ")";
	if (cameras.empty())
		return Result<LcCameraInfo>::failure(
			-ENODEV, "libcamera finds no camera (sensor connected? dtoverlay / camera_auto_detect "
				 "in config.txt?)");
	const std::string t = target.empty() ? "0" : target;
	const bool index = std::all_of(t.begin(), t.end(), [](char c) { return c >= '0' && c <= '9'; });
	if (index) {
		const unsigned long i = std::strtoul(t.c_str(), nullptr, 10);
		if (t.size() < 4 && i < cameras.size())
			return cameras[i];
	} else {
		for (const auto &c : cameras)
			if (c.id == t)
				return c;
	}
	return Result<LcCameraInfo>::failure(-ENODEV, "no camera '" + t + "' (there are: " + list + ")");
}

std::pair<double, double> colourGainsForKelvin(double kelvin)
{
	/* Tanner Helland's fit of the blackbody's sRGB colour (1000..40000 K), 0..255. */
	const double t = std::clamp(kelvin, 1000.0, 40000.0) / 100.0;
	double r, g, b;
	if (t <= 66.0) {
		r = 255.0;
		g = 99.4708025861 * std::log(t) - 161.1195681661;
	} else {
		r = 329.698727446 * std::pow(t - 60.0, -0.1332047592);
		g = 288.1221695283 * std::pow(t - 60.0, -0.0755148492);
	}
	if (t >= 66.0)
		b = 255.0;
	else if (t <= 19.0)
		b = 1.0;
	else
		b = 138.5177312231 * std::log(t - 10.0) - 305.0447927307;
	r = std::clamp(r, 1.0, 255.0);
	g = std::clamp(g, 1.0, 255.0);
	b = std::clamp(b, 1.0, 255.0);
	/* The gains that turn that light grey: green over red, green over blue. */
	return {g / r, g / b};
}

LibcameraCamera::LibcameraCamera(std::string target, unsigned bufferCount, std::unique_ptr<LcBackend> backend)
	: target_(std::move(target)), bufferCount_(std::max(3u, bufferCount)), backend_(std::move(backend))
{
}

LibcameraCamera::~LibcameraCamera()
{
	close();
}

std::string LibcameraCamera::description() const
{
	std::string d = "libcamera:" + (target_.empty() ? std::string("0") : target_);
	if (!info_.id.empty())
		d += " (" + info_.model + ", " + info_.id + ")";
	return d;
}

int LibcameraCamera::doOpen(const CameraFormat &requested, CameraFormat &granted)
{
	if (int ret = backend_->startManager(); ret < 0)
		return fail(ret, "libcamera camera manager: " + errorName(ret));
	auto chosen = selectLibcameraCamera(backend_->cameras(), target_);
	if (!chosen)
		return fail(chosen.error(), chosen.message());
	info_ = *chosen;
	if (int ret = backend_->acquire(info_.id); ret < 0)
		return fail(ret, info_.id + ": " + errorName(ret) +
					 (ret == -EBUSY ? " (in use by another program: libcamera-hello, a daemon?)" : ""));
	acquired_ = true;
	support_ = backend_->controlSupport();
	if (!support_.frameDuration)
		logger()->info("{}: no FrameDurationLimits: the camera keeps its own frame rate", info_.id);
	auto bail = [&](int ret, std::string why) {
		backend_->release();
		acquired_ = false;
		return fail(ret, std::move(why));
	};

	std::vector<LcStreamOption> options;
	if (int ret = backend_->streamOptions(options); ret < 0)
		return bail(ret, info_.id + ": stream formats: " + errorName(ret));
	std::vector<V4l2SizeOption> sizes;
	for (const auto &o : options) {
		const uint32_t v = lcToV4l2Fourcc(o.fourcc);
		if (!v)
			continue; // Bayer and others: not converted here
		for (const auto &[w, h] : o.sizes)
			sizes.push_back({v, w, h, {}});
	}
	auto choice = chooseV4l2Format(sizes, requested);
	if (!choice)
		return bail(choice.error(), info_.id + ": " + choice.message());
	uint32_t drm = 0;
	for (const auto &o : options)
		if (lcToV4l2Fourcc(o.fourcc) == choice->fourcc)
			drm = o.fourcc;

	stream_ = {};
	stream_.fourcc = drm;
	stream_.width = choice->width;
	stream_.height = choice->height;
	stream_.bufferCount = bufferCount_;
	if (int ret = backend_->configure(stream_); ret < 0)
		return bail(ret, info_.id + ": configuring " + fourccName(drm) + " " + std::to_string(choice->width) +
					 "x" + std::to_string(choice->height) + ": " + errorName(ret));
	const uint32_t v4l2 = lcToV4l2Fourcc(stream_.fourcc);
	if (!v4l2 || !v4l2CanConvert(v4l2, requested.format))
		return bail(-ENOTSUP, info_.id + ": the pipeline adjusted the stream to " +
					      fourccName(stream_.fourcc) + ", which is not converted to " +
					      pixelFormatName(requested.format));
	if (stream_.bufferCount < 3)
		return bail(-ENOMEM, info_.id + ": " + std::to_string(stream_.bufferCount) +
					     " buffers, at least 3 are needed");
	if (stream_.stride < stream_.width)
		stream_.stride = stream_.width; // formats whose stride libcamera leaves 0

	output_ = requested.format;
	frameDurationNs_ = int64_t(std::llround(1e9 / requested.fps));
	controls_ = {};
	controls_.frameDurationUs = frameDurationNs_ / kNsPerUs;
	granted.width = stream_.width;
	granted.height = stream_.height;
	granted.format = output_;
	granted.fps = requested.fps;
	logger()->info("{}: {} {}x{} stride {}, {} buffers", info_.id, fourccName(stream_.fourcc),
		       stream_.width, stream_.height, stream_.stride, stream_.bufferCount);
	return 0;
}

int LibcameraCamera::doSetControls(const CameraControls &c)
{
	/* As the V4L2 driver: a control the camera does not have is -ENOTSUP, nothing changed. */
	auto missing = [&](const char *control, const char *what) {
		return fail(-ENOTSUP, info_.id + ": the camera has no " + control + " control: no " + what +
					      " through libcamera" +
					      (support_.frameDuration ? "" : " (a USB camera: v4l2:/dev/videoN has its controls)"));
	};
	if (c.exposureUs && !support_.exposure)
		return missing("ExposureTime", "manual exposure");
	if (c.autoExposure && !c.exposureUs && !support_.aeEnable)
		return missing("AeEnable", "auto exposure switch");
	if (c.analogueGain && !support_.analogueGain)
		return missing("AnalogueGain", "gain");
	if ((c.colourGains || c.whiteBalanceK) && !support_.colourGains)
		return missing("ColourGains", "manual white balance");
	if (c.exposureUs && support_.frameDuration && *c.exposureUs * 1000.0 > double(frameDurationNs_))
		return fail(-EINVAL, info_.id + ": exposure " + std::to_string(std::lround(*c.exposureUs)) +
					     " us is longer than the frame duration the rate pins (" +
					     std::to_string(frameDurationNs_ / kNsPerUs) + " us at " +
					     std::to_string(1e9 / double(frameDurationNs_)) +
					     " fps): every frame would be stale; lower the exposure or the fps");
	if (c.exposureUs) {
		controls_.exposureUs = int32_t(std::lround(*c.exposureUs));
		controls_.aeEnable = false;
	} else if (c.autoExposure) {
		controls_.aeEnable = *c.autoExposure;
		if (*c.autoExposure)
			controls_.exposureUs.reset();
	}
	if (c.analogueGain)
		controls_.analogueGain = float(*c.analogueGain);
	if (c.colourGains || c.whiteBalanceK) {
		/* ColourTemperature is only metadata in libcamera 0.0.3: manual white balance is gains. */
		const auto gains = c.colourGains ? *c.colourGains : colourGainsForKelvin(*c.whiteBalanceK);
		if (!(gains.first > 0.0 && gains.first < 32.0 && gains.second > 0.0 && gains.second < 32.0))
			return fail(-EINVAL, info_.id + ": colour gains must be in (0, 32)");
		controls_.awbEnable = false;
		controls_.colourGains = std::pair<float, float>(float(gains.first), float(gains.second));
		if (c.whiteBalanceK)
			controls_.colourTempK = int32_t(std::lround(*c.whiteBalanceK));
	}
	/* Queued requests keep what they had; grab() tells their frames by the metadata. */
	return 0;
}

int LibcameraCamera::doStart()
{
	if (int ret = backend_->start(controls_); ret < 0)
		return fail(ret, info_.id + ": start: " + errorName(ret));
	for (unsigned i = 0; i < stream_.bufferCount; ++i)
		if (int ret = backend_->queue(i, controls_); ret < 0) {
			backend_->stop();
			return fail(ret, info_.id + ": queueing request " + std::to_string(i) + ": " + errorName(ret));
		}
	return 0;
}

int LibcameraCamera::doStop()
{
	if (int ret = backend_->stop(); ret < 0 && ret != -ENODEV)
		return fail(ret, info_.id + ": stop: " + errorName(ret));
	return 0;
}

void LibcameraCamera::doClose()
{
	if (acquired_)
		backend_->release();
	acquired_ = false;
}

int LibcameraCamera::doGrab(int64_t notBeforeNs, int64_t deadlineNs, Frame &frame)
{
	const uint64_t staleBefore = staleDropped_;
	for (;;) {
		const int64_t now = backend_->nowNs();
		if (now >= deadlineNs)
			return fail(-ETIMEDOUT, info_.id + ": no fresh frame in time (" +
							std::to_string(staleDropped_ - staleBefore) + " stale dropped)");
		LcCompletion c;
		int ret = backend_->waitCompletion(int((deadlineNs - now + kNsPerMs - 1) / kNsPerMs), c);
		if (ret == -ETIMEDOUT)
			continue;
		if (ret == -ENODEV)
			return fail(ret, info_.id + ": camera disconnected");
		if (ret < 0)
			return fail(ret, info_.id + ": waiting for a request: " + errorName(ret));
		if (c.cancelled) {
			/* Queued again at once: a request that is not requeued is a buffer lost for good. */
			++failedRequeued_;
			if (int q = backend_->queue(c.buffer, controls_); q < 0)
				return fail(q, info_.id + ": requeue after a " + (c.error ? "frame error" : "cancelled request") +
						       ": " + errorName(q));
			continue;
		}

		const int64_t arrived = backend_->nowNs();
		int64_t start;
		if (c.sensorTimestampNs && std::llabs(*c.sensorTimestampNs - arrived) < kPlausibleNs) {
			/* Start of frame: the first row's exposure ended then. */
			const int64_t exposure =
				(c.exposureUs ? *c.exposureUs : controls_.exposureUs.value_or(int32_t(frameDurationNs_ / kNsPerUs))) *
				kNsPerUs;
			start = *c.sensorTimestampNs - exposure;
		} else {
			const int64_t exposure = (c.exposureUs ? *c.exposureUs : controls_.exposureUs.value_or(0)) * kNsPerUs;
			const int64_t duration = c.frameDurationUs ? *c.frameDurationUs * kNsPerUs : frameDurationNs_;
			start = arrived - duration - exposure;
		}
		bool stale = start < notBeforeNs;
		if (!stale && controls_.exposureUs && c.exposureUs) {
			/* Sensors quantise exposure to lines: allow 5 % or 50 us. */
			const double want = *controls_.exposureUs;
			stale = std::abs(*c.exposureUs - want) > std::max(0.05 * want, 50.0);
		}
		if (stale) {
			++staleDropped_;
			if (int q = backend_->queue(c.buffer, controls_); q < 0)
				return fail(q, info_.id + ": requeue: " + errorName(q));
			continue;
		}
		frame.allocate(stream_.width, stream_.height, output_);
		ret = convertV4l2Image(lcToV4l2Fourcc(stream_.fourcc), c.data, c.bytesused, stream_.stride, frame);
		if (int q = backend_->queue(c.buffer, controls_); q < 0)
			return fail(q, info_.id + ": requeue: " + errorName(q));
		if (ret < 0)
			return fail(ret, info_.id + ": converting " + fourccName(stream_.fourcc) + ": " + errorName(ret));
		frame.sequence = c.sequence;
		frame.timestampNs = start;
		return 0;
	}
}

} // namespace relicscan::drivers

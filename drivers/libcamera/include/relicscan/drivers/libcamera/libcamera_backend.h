#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <utility>
#include <string>
#include <vector>

namespace relicscan::drivers {

struct LcCameraInfo {
	std::string id;    // "/base/soc/i2c0mux/i2c@1/imx219@10"
	std::string model; // "imx219"
};

/* A format the still stream offers: a DRM fourcc (libcamera's PixelFormat) and sizes. */
struct LcStreamOption {
	uint32_t fourcc = 0;
	std::vector<std::pair<uint32_t, uint32_t>> sizes;
};

struct LcStreamConfig {
	uint32_t fourcc = 0;
	uint32_t width = 0;
	uint32_t height = 0;
	uint32_t stride = 0;
	uint32_t frameSize = 0;
	unsigned bufferCount = 0;
};

/* Controls for a request (unset: not sent). */
struct LcControls {
	std::optional<int32_t> exposureUs;    // ExposureTime
	std::optional<float> analogueGain;    // AnalogueGain
	std::optional<bool> aeEnable;         // AeEnable
	std::optional<bool> awbEnable;        // AwbEnable
	std::optional<int32_t> colourTempK;   // (metadata only in 0.0.3: not sent, see colourGains)
	std::optional<std::pair<float, float>> colourGains; // ColourGains {red, blue}: manual white balance
	std::optional<int64_t> frameDurationUs; // FrameDurationLimits {d, d}
};

/* The controls a camera takes (its Camera::controls()): the UVC pipeline of 0.0.3 has only
 * ExposureTime, AeEnable and AnalogueGain of these (and Brightness, Contrast, Saturation). */
struct LcControlSupport {
	bool exposure = true;      // ExposureTime
	bool analogueGain = true;  // AnalogueGain
	bool aeEnable = true;      // AeEnable
	bool colourGains = true;   // ColourGains with AwbEnable
	bool frameDuration = true; // FrameDurationLimits
};

/* A completed request, as the driver needs it. */
struct LcCompletion {
	unsigned buffer = 0;
	bool cancelled = false;  // the request was cancelled, or its buffer completed with an error
	bool error = false;      // (of those: FrameMetadata::FrameError)
	uint32_t sequence = 0;
	std::optional<int64_t> sensorTimestampNs; // SensorTimestamp metadata
	std::optional<int32_t> exposureUs;        // ExposureTime metadata: what the frame really had
	std::optional<int64_t> frameDurationUs;   // FrameDuration metadata
	const uint8_t *data = nullptr;            // the mapped image (planes contiguous)
	size_t bytesused = 0;
};

/*
 * The seam between the libcamera driver and libcamera 0.0.3: camera manager, one still stream,
 * a request per buffer, completions. libcamera_session.cpp implements it; tests script it.
 * Errors: negative errno (libcamera returns those too).
 */
class LcBackend
{
public:
	virtual ~LcBackend() = default;

	virtual int startManager() = 0;
	virtual std::vector<LcCameraInfo> cameras() = 0;
	virtual int acquire(const std::string &id) = 0;
	/* After acquire(). */
	virtual LcControlSupport controlSupport() { return {}; }
	/* The still stream's formats (StreamRole::StillCapture). */
	virtual int streamOptions(std::vector<LcStreamOption> &options) = 0;
	/* Configures and validates; config comes back as adjusted; then allocates and maps buffers. */
	virtual int configure(LcStreamConfig &config) = 0;
	virtual int start(const LcControls &controls) = 0;
	/* Queues the request of a buffer (reused), with controls. */
	virtual int queue(unsigned buffer, const LcControls &controls) = 0;
	/* 0, -ETIMEDOUT, -ENODEV (camera disconnected). */
	virtual int waitCompletion(int timeoutMs, LcCompletion &completion) = 0;
	virtual int stop() = 0;
	virtual void release() = 0;
	virtual int64_t nowNs() = 0; // CLOCK_MONOTONIC
};

} // namespace relicscan::drivers

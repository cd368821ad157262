#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>

#include "relicscan/drivers/device.h"
#include "relicscan/drivers/image.h"

namespace relicscan::drivers {

/* What is asked of a camera; open() says what was granted (the nearest the device has). */
struct CameraFormat {
	uint32_t width = 1280;
	uint32_t height = 960;
	PixelFormat format = PixelFormat::Grey8;
	double fps = 15.0;
};

/* Unset fields are left as they are. */
struct CameraControls {
	std::optional<double> exposureUs;    // manual exposure (turns auto exposure off)
	std::optional<double> analogueGain;  // 1.0 = unity
	std::optional<double> whiteBalanceK; // colour temperature (turns auto white balance off)
	/* Manual white balance as {red, blue} gains (green 1), where a driver takes gains (libcamera):
	 * wins over whiteBalanceK, which is turned into gains by a blackbody approximation there. */
	std::optional<std::pair<double, double>> colourGains;
	std::optional<bool> autoExposure;    // explicit AE on/off (ignored when exposureUs is set)

	bool any() const { return exposureUs || analogueGain || whiteBalanceK || colourGains || autoExposure; }
};

/* "exposure 8000 us, gain 2.00, white balance 4600 K" (what is set; "as the camera has them"). */
std::string describeControls(const CameraControls &controls);

struct CameraConfig {
	std::string device = "mock"; // "v4l2:/dev/video0", "libcamera:0" (index or id), "sim", "mock"
	CameraFormat format;
	CameraControls controls;
	unsigned bufferCount = 4; // V4L2 / libcamera buffers (>= 3)
};

/*
 * A camera. grab() returns the first frame whose exposure began at or after notBeforeNs (on
 * CLOCK_MONOTONIC): frames exposed before (stale: queued while the projector still showed the
 * previous pattern) are dropped and their buffers requeued. So a caller shows a pattern, gets the
 * time it reached the screen, and grabs with that time; no fixed sleep anywhere.
 */
class Camera : public Device
{
public:
	DeviceKind kind() const override { return DeviceKind::Camera; }

	[[nodiscard]] int open(const CameraFormat &requested);
	[[nodiscard]] int setControls(const CameraControls &controls);
	[[nodiscard]] int start();
	int stop();
	void close();
	/* 0, -ETIMEDOUT (no fresh frame within timeoutNs), -ENODEV (device gone), else error. */
	[[nodiscard]] int grab(int64_t notBeforeNs, int64_t timeoutNs, Frame &frame);

	bool isOpen() const { return open_; }
	bool isStreaming() const { return streaming_; }
	/* The granted format (valid after open()). */
	const CameraFormat &format() const { return format_; }

	/* Controls open() applies once the device is open (the factory sets them from the config's
	 * [camera] keys): a control the camera lacks fails open() with its reason, the device closed. */
	void setConfiguredControls(const CameraControls &controls) { configured_ = controls; }
	const CameraControls &configuredControls() const { return configured_; }
	/* The controls as the device has them now (V4L2: read back from the driver; otherwise those
	 * applied). Open only. */
	CameraControls readControls() const { return doReadControls(); }

protected:
	virtual int doOpen(const CameraFormat &requested, CameraFormat &granted) = 0;
	virtual int doSetControls(const CameraControls &controls) = 0;
	virtual int doStart() = 0;
	virtual int doStop() = 0;
	virtual void doClose() = 0;
	/* deadlineNs is absolute CLOCK_MONOTONIC. */
	virtual int doGrab(int64_t notBeforeNs, int64_t deadlineNs, Frame &frame) = 0;
	/* What the device reports; by default the controls set since open(). */
	virtual CameraControls doReadControls() const { return applied_; }

private:
	CameraFormat format_;
	CameraControls configured_;
	CameraControls applied_;
	bool open_ = false;
	bool streaming_ = false;
};

} // namespace relicscan::drivers

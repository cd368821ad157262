#pragma once

#include <cstdint>
#include <string>

#include "relicscan/drivers/device.h"
#include "relicscan/drivers/image.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

struct DisplayMode {
	uint32_t width = 0;
	uint32_t height = 0;
	double refreshHz = 0.0;
	std::string name; // "1920x1080"
};

/* "1920x1080" or "1920x1080@60" (refreshHz 0 when not given). */
Result<DisplayMode> parseDisplayMode(const std::string &text);

struct ProjectorConfig {
	std::string device = "mock"; // "drm:/dev/dri/card0", "sim", "mock[:faults]"
	std::string connector;       // "" = first connected, else "HDMI-A-1", "DSI-1", ...
	std::string mode;            // "" = preferred, else "1920x1080" or "1920x1080@60"
};

/*
 * A projector used as a full-screen display. show() returns once the image is on screen and
 * says when it got there (CLOCK_MONOTONIC of the flip). Images in Grey8 or Rgb8; one of another
 * size than the mode is centred, black around, cropped if larger (pixels are never scaled: a
 * pattern's columns must stay the projector's columns).
 */
class Projector : public Device
{
public:
	DeviceKind kind() const override { return DeviceKind::Projector; }

	[[nodiscard]] int open();
	[[nodiscard]] int show(const ImageView &image, int64_t &shownAtNs);
	[[nodiscard]] int blank(int64_t &shownAtNs);
	/* Gives the display back as it was (the previous mode restored). */
	void close();

	bool isOpen() const { return open_; }
	const DisplayMode &mode() const { return mode_; }

	/* Added to every time show() and blank() return: from the flip (vblank) to the light on the
	 * relic, i.e. scan-out and the projector's input lag, as measureProjectorLatency() measures
	 * it (projector_latency.h). 0 until set: the station sets it from its calibration. */
	void setLatencyNs(int64_t latencyNs) { latencyNs_ = latencyNs; }
	int64_t latencyNs() const { return latencyNs_; }

protected:
	virtual int doOpen(DisplayMode &mode) = 0;
	/* image is Grey8 or Rgb8 and valid; blank() shows a black image through this too. */
	virtual int doShow(const ImageView &image, int64_t &shownAtNs) = 0;
	virtual void doClose() = 0;

private:
	DisplayMode mode_;
	bool open_ = false;
	int64_t latencyNs_ = 0;
};

} // namespace relicscan::drivers

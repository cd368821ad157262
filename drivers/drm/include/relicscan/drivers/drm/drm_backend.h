#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

struct DrmMode {
	uint32_t width = 0;
	uint32_t height = 0;
	double refreshHz = 0.0;
	bool preferred = false;
	std::string name; // the kernel's ("1920x1080")
	int index = -1;   // in its connector's list (the backend keeps the kernel's struct)
};

struct DrmConnectorInfo {
	uint32_t id = 0;
	std::string name; // "HDMI-A-1"
	bool connected = false;
	std::vector<DrmMode> modes;
	std::vector<uint32_t> crtcs; // CRTCs that can drive it, the one driving it now first
};

/* A scanout buffer: a dumb buffer, its framebuffer and its mapping (XRGB8888). */
struct DrmBuffer {
	uint32_t width = 0;
	uint32_t height = 0;
	uint32_t pitch = 0;
	uint64_t size = 0;
	uint32_t handle = 0;
	uint32_t fbId = 0;
	uint8_t *map = nullptr;
};

struct DrmFlipEvent {
	uint64_t userData = 0;
	uint32_t sequence = 0;   // vblank counter
	int64_t timestampNs = 0; // of the vblank that showed the new buffer
};

/*
 * The seam between the DRM projector and libdrm: the calls it makes, nothing else.
 * drm_device.cpp implements it with libdrm; tests give a scripted card. Errors: negative errno.
 */
class DrmBackend
{
public:
	virtual ~DrmBackend() = default;

	/* Opens the card, becomes DRM master, checks dumb-buffer support. */
	virtual int open(const std::string &path) = 0;
	virtual void close() = 0;
	/* Whether vblank timestamps are CLOCK_MONOTONIC (DRM_CAP_TIMESTAMP_MONOTONIC). */
	virtual bool monotonicTimestamps() = 0;
	virtual int connectors(std::vector<DrmConnectorInfo> &out) = 0;
	/* Remembers what a CRTC shows now, to put it back with restoreCrtc(). */
	virtual int saveCrtc(uint32_t crtcId) = 0;
	virtual int restoreCrtc(uint32_t crtcId, uint32_t connectorId) = 0;
	virtual int createBuffer(uint32_t width, uint32_t height, DrmBuffer &buffer) = 0;
	virtual void destroyBuffer(DrmBuffer &buffer) = 0;
	virtual int setCrtc(uint32_t crtcId, uint32_t fbId, uint32_t connectorId, const DrmMode &mode) = 0;
	/* Queues a flip to fbId at the next vblank, with an event carrying userData. */
	virtual int pageFlip(uint32_t crtcId, uint32_t fbId, uint64_t userData) = 0;
	/* Waits for a flip event: 0, -ETIMEDOUT. */
	virtual int waitFlip(int timeoutMs, DrmFlipEvent &event) = 0;
	virtual int64_t nowNs() = 0; // CLOCK_MONOTONIC
};

/* What hw-check lists. */
struct DrmCardInfo {
	std::string path;
	std::string driver;
	std::vector<DrmConnectorInfo> connectors;
	std::string error;
};

} // namespace relicscan::drivers

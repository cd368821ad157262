#include "relicscan/drivers/inventory.h"

#include <cerrno>
#include <cstdio>

#include "relicscan/drivers/v4l2/v4l2_format.h"
#ifdef RELICSCAN_HAVE_GPIOD
#include "relicscan/drivers/gpiod/gpiod_chip.h"
#endif
#ifdef RELICSCAN_HAVE_DRM
#include "relicscan/drivers/drm/drm_device.h"
#endif

namespace relicscan::drivers {

namespace {

std::string fpsList(const std::vector<double> &fps)
{
	if (fps.empty())
		return "rate not listed";
	std::string s;
	for (double f : fps) {
		char b[16];
		std::snprintf(b, sizeof(b), "%g", f);
		s += (s.empty() ? "" : " ") + std::string(b);
	}
	return s + " fps";
}

std::string modeText(const DrmMode &m)
{
	char b[64];
	std::snprintf(b, sizeof(b), "%ux%u@%.2f%s", m.width, m.height, m.refreshHz, m.preferred ? "*" : "");
	return b;
}

} // namespace

InventorySection formatGpioInventory(const Result<std::vector<GpioChipInfo>> &chips)
{
	InventorySection s{"gpio", {}, {}, {}};
	if (!chips) {
		s.missing.push_back(chips.message());
		return s;
	}
	for (const auto &c : chips.value()) {
		s.lines.push_back(c.path + " [" + c.label + "] " + std::to_string(c.lines.size()) + " lines");
		for (const auto &l : c.lines) {
			std::string line = "  " + std::to_string(l.offset) + " " + (l.name.empty() ? "-" : l.name) + " " +
					   (l.output ? "output" : "input") + (l.activeLow ? " active-low" : "");
			if (l.used)
				line += " used by " + (l.consumer.empty() ? std::string("kernel") : l.consumer);
			s.lines.push_back(line);
		}
	}
	if (chips->empty())
		s.missing.push_back("no GPIO chip");
	return s;
}

InventorySection formatV4l2Inventory(const std::vector<V4l2DeviceInfo> &devices)
{
	InventorySection s{"v4l2", {}, {}, {}};
	size_t capture = 0;
	for (const auto &d : devices) {
		if (!d.error.empty() && d.driver.empty()) {
			s.lines.push_back(d.path + ": " + d.error);
			continue;
		}
		s.lines.push_back(d.path + " " + d.driver + " \"" + d.card + "\" " + d.bus +
				  (d.capture ? ": capture" : ": not a capture node"));
		if (!d.error.empty())
			s.lines.push_back("  " + d.error);
		if (!d.capture)
			continue;
		++capture;
		if (s.preferred.empty())
			s.preferred = "v4l2:" + d.path;
		for (const auto &f : d.formats)
			s.lines.push_back("  " + fourccName(f.fourcc) + " " + std::to_string(f.width) + "x" +
					  std::to_string(f.height) + " " + fpsList(f.fps));
		for (const auto &c : d.controls)
			s.lines.push_back("  control \"" + c.name + "\" " + std::to_string(c.minimum) + ".." +
					  std::to_string(c.maximum) + " default " + std::to_string(c.defaultValue) +
					  (c.readable ? " now " + std::to_string(c.value) : ""));
	}
	if (devices.empty())
		s.missing.push_back("no /dev/video* (no camera plugged in, or its driver not loaded)");
	else if (capture == 0)
		s.missing.push_back("no video capture node among " + std::to_string(devices.size()) + " video devices");
	return s;
}

InventorySection formatLibcameraInventory(const Result<std::vector<LcCameraListing>> &cameras)
{
	InventorySection s{"libcamera", {}, {}, {}};
	if (!cameras) {
		s.missing.push_back(cameras.message());
		return s;
	}
	for (size_t i = 0; i < cameras->size(); ++i) {
		const auto &c = cameras.value()[i];
		s.lines.push_back(std::to_string(i) + ": " + c.info.model + " " + c.info.id);
		if (!c.error.empty())
			s.lines.push_back("  " + c.error);
		for (const auto &o : c.stillFormats) {
			std::string sizes;
			for (const auto &[w, h] : o.sizes)
				sizes += " " + std::to_string(w) + "x" + std::to_string(h);
			s.lines.push_back("  " + fourccName(o.fourcc) + sizes);
		}
	}
	if (!cameras->empty())
		s.preferred = "libcamera:0";
	if (cameras->empty())
		s.missing.push_back("libcamera finds no camera (sensor cable? camera_auto_detect=1 or a "
				    "dtoverlay in config.txt?)");
	return s;
}

InventorySection formatDrmInventory(const Result<std::vector<DrmCardInfo>> &cards)
{
	InventorySection s{"drm", {}, {}, {}};
	if (!cards) {
		s.missing.push_back(cards.message());
		return s;
	}
	size_t connected = 0;
	for (const auto &card : cards.value()) {
		s.lines.push_back(card.path + (card.driver.empty() ? "" : " (" + card.driver + ")") +
				  (card.error.empty() ? "" : ": " + card.error));
		for (const auto &c : card.connectors) {
			std::string modes;
			for (size_t i = 0; i < c.modes.size() && i < 8; ++i)
				modes += " " + modeText(c.modes[i]);
			if (c.modes.size() > 8)
				modes += " (+" + std::to_string(c.modes.size() - 8) + ")";
			s.lines.push_back("  " + c.name + (c.connected ? " connected" : " disconnected") + modes);
			connected += c.connected;
			if (c.connected && !c.modes.empty() && s.preferred.empty())
				s.preferred = "drm:" + card.path;
		}
	}
	if (cards->empty())
		s.missing.push_back("no DRM card");
	else if (connected == 0)
		s.missing.push_back("no display connected (projector off, or HDMI cable?)");
	return s;
}

std::vector<InventorySection> takeInventory(V4l2Io &io)
{
	std::vector<InventorySection> out;
#ifdef RELICSCAN_HAVE_GPIOD
	out.push_back(formatGpioInventory(listGpiodChips()));
#else
	out.push_back({"gpio", {}, {"built without libgpiod (RELICSCAN_WITH_GPIOD=OFF)"}});
#endif
	out.push_back(formatV4l2Inventory(probeV4l2Devices(io)));
#ifdef RELICSCAN_HAVE_LIBCAMERA
	out.push_back(formatLibcameraInventory(listLibcameraCameras()));
#else
	out.push_back({"libcamera", {}, {"built without libcamera (RELICSCAN_WITH_LIBCAMERA=OFF)"}});
#endif
#ifdef RELICSCAN_HAVE_DRM
	out.push_back(formatDrmInventory(listDrmCards()));
#else
	out.push_back({"drm", {}, {"built without libdrm (RELICSCAN_WITH_DRM=OFF)"}});
#endif
	return out;
}

} // namespace relicscan::drivers

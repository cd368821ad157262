#pragma once

#include <functional>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "relicscan/drivers/button.h"
#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/device.h"
#include "relicscan/drivers/projector.h"
#include "relicscan/drivers/result.h"
#include "relicscan/drivers/status_led.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers {

/*
 * A device string: "scheme" or "scheme:target". Schemes are lower-case [a-z0-9_-]+.
 *   mock                    mock[:fault,fault...]  faults: fail-after=N, gone, timeout, stall
 *   sim                     the virtual rig (registered by the sim library)
 *   gpiod:/dev/gpiochip0    (or gpiod:0, gpiod:gpiochip0, or the chip's label: gpiod:pinctrl-rp1)
 *   v4l2:/dev/video0
 *   libcamera:0             index in the camera manager's list, or a camera id
 *   drm:/dev/dri/card0
 */
struct DeviceUri {
	std::string scheme;
	std::string target; // may be empty
	std::string text;   // as given
};

Result<DeviceUri> parseDeviceUri(const std::string &text);

using DeviceConfig =
	std::variant<TurntableConfig, ButtonConfig, StatusLedConfig, CameraConfig, ProjectorConfig>;

/* Makes a device of the config's kind from a parsed string; the config's alternative matches the
 * kind the creator was registered for. The device comes back not yet opened/enabled. */
using Creator = std::function<Result<std::unique_ptr<Device>>(const DeviceUri &uri,
							      const DeviceConfig &config)>;

/*
 * Registers a backend for one kind of device. 0, -EEXIST (scheme taken for that kind), -EINVAL
 * (bad scheme name, empty creator). Thread-safe. The built-in ones (mock, and gpiod, v4l2,
 * libcamera, drm when built) are there from the first call on; other libraries register theirs
 * explicitly (the sim library: registerBackend(DeviceKind::Camera, "sim", ...)), before the
 * station creates its devices.
 */
int registerBackend(DeviceKind kind, std::string scheme, Creator fn);
bool unregisterBackend(DeviceKind kind, const std::string &scheme);

/* Schemes registered for a kind, sorted. */
std::vector<std::string> registeredSchemes(DeviceKind kind);

/* Each parses config.device, finds the backend and calls it. Failures: -EINVAL (bad string),
 * -ENOENT (no backend of that scheme for the kind; the message lists the ones there are), or
 * what the backend says. */
Result<std::unique_ptr<Turntable>> createTurntable(const TurntableConfig &config);
Result<std::unique_ptr<Button>> createButton(const ButtonConfig &config);
Result<std::unique_ptr<StatusLed>> createStatusLed(const StatusLedConfig &config);
Result<std::unique_ptr<Camera>> createCamera(const CameraConfig &config);
Result<std::unique_ptr<Projector>> createProjector(const ProjectorConfig &config);

} // namespace relicscan::drivers

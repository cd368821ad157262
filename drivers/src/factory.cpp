#include "relicscan/drivers/factory.h"

#include <algorithm>
#include <cerrno>
#include <map>
#include <mutex>
#include <utility>

#include "relicscan/common/log.h"
#include "relicscan/drivers/backend_entry.h"
#include "relicscan/drivers/mock/mock_backends.h"
#ifdef RELICSCAN_HAVE_GPIOD
#include "relicscan/drivers/gpiod/gpiod_backends.h"
#endif
#ifdef RELICSCAN_HAVE_V4L2
#include "relicscan/drivers/v4l2/v4l2_backends.h"
#endif
#ifdef RELICSCAN_HAVE_LIBCAMERA
#include "relicscan/drivers/libcamera/libcamera_backends.h"
#endif
#ifdef RELICSCAN_HAVE_DRM
#include "relicscan/drivers/drm/drm_backends.h"
#endif

namespace relicscan::drivers {

namespace {

struct Registry {
	std::mutex mutex;
	std::map<std::pair<DeviceKind, std::string>, Creator> creators;
};

bool validScheme(const std::string &scheme)
{
	if (scheme.empty() || scheme.size() > 32)
		return false;
	return std::all_of(scheme.begin(), scheme.end(), [](char c) {
		return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
	});
}

void insertAll(Registry &r, std::vector<BackendEntry> entries)
{
	for (auto &e : entries)
		r.creators.emplace(std::make_pair(e.kind, e.scheme), std::move(e.create));
}

/* The registry with the built-in backends in it; caller holds no lock. */
Registry &registry()
{
	static Registry *r = [] {
		auto *reg = new Registry;
		insertAll(*reg, mockBackends());
#ifdef RELICSCAN_HAVE_GPIOD
		insertAll(*reg, gpiodBackends());
#endif
#ifdef RELICSCAN_HAVE_V4L2
		insertAll(*reg, v4l2Backends());
#endif
#ifdef RELICSCAN_HAVE_LIBCAMERA
		insertAll(*reg, libcameraBackends());
#endif
#ifdef RELICSCAN_HAVE_DRM
		insertAll(*reg, drmBackends());
#endif
		return reg;
	}();
	return *r;
}

std::string joined(const std::vector<std::string> &v)
{
	std::string s;
	for (const auto &x : v)
		s += (s.empty() ? "" : ", ") + x;
	return s.empty() ? "none" : s;
}

template<typename Interface, typename Config>
Result<std::unique_ptr<Interface>> create(DeviceKind kind, const Config &config)
{
	using R = Result<std::unique_ptr<Interface>>;
	auto uri = parseDeviceUri(config.device);
	if (!uri)
		return R::failure(uri.error(), uri.message());
	Creator creator;
	{
		Registry &r = registry();
		std::lock_guard lock(r.mutex);
		auto it = r.creators.find({kind, uri->scheme});
		if (it != r.creators.end())
			creator = it->second;
	}
	if (!creator)
		return R::failure(-ENOENT, std::string(deviceKindName(kind)) + " '" + config.device +
						   "': no backend '" + uri->scheme + "' (built: " +
						   joined(registeredSchemes(kind)) + ")");
	auto device = creator(*uri, DeviceConfig{config});
	if (!device)
		return R::failure(device.error(), std::string(deviceKindName(kind)) + " '" +
							  config.device + "': " + device.message());
	if (!device.value() || device.value()->kind() != kind)
		return R::failure(-EINVAL, std::string(deviceKindName(kind)) + " '" + config.device +
						   "': the backend made a device of another kind");
	std::unique_ptr<Interface> typed(static_cast<Interface *>(device.value().release()));
	log::category("drivers")->debug("{}: {}", deviceKindName(kind), typed->description());
	return R(std::move(typed));
}

} // namespace

std::string devicePath(const std::string &target, const std::string &dir)
{
	if (target.empty() || target.find('/') != std::string::npos)
		return target;
	return dir + target;
}

Result<DeviceUri> parseDeviceUri(const std::string &text)
{
	if (text.empty())
		return Result<DeviceUri>::failure(-EINVAL, "empty device string (expected e.g. mock, "
							   "sim, gpiod:/dev/gpiochip0)");
	for (char c : text)
		if (c <= ' ' || c == 0x7f)
			return Result<DeviceUri>::failure(
				-EINVAL, "device string '" + text + "' contains blanks or control characters");
	DeviceUri uri;
	uri.text = text;
	const auto colon = text.find(':');
	uri.scheme = text.substr(0, colon);
	if (colon != std::string::npos) {
		uri.target = text.substr(colon + 1);
		if (uri.target.empty())
			return Result<DeviceUri>::failure(
				-EINVAL, "device string '" + text + "': nothing after ':'");
	}
	if (!validScheme(uri.scheme))
		return Result<DeviceUri>::failure(
			-EINVAL, "device string '" + text + "': scheme '" + uri.scheme +
					 "' must be lower-case letters, digits, '-' or '_'");
	return uri;
}

int registerBackend(DeviceKind kind, std::string scheme, Creator fn)
{
	if (!validScheme(scheme) || !fn)
		return -EINVAL;
	Registry &r = registry();
	std::lock_guard lock(r.mutex);
	auto [it, inserted] = r.creators.emplace(std::make_pair(kind, std::move(scheme)), std::move(fn));
	return inserted ? 0 : -EEXIST;
}

bool unregisterBackend(DeviceKind kind, const std::string &scheme)
{
	Registry &r = registry();
	std::lock_guard lock(r.mutex);
	return r.creators.erase({kind, scheme}) > 0;
}

std::vector<std::string> registeredSchemes(DeviceKind kind)
{
	Registry &r = registry();
	std::lock_guard lock(r.mutex);
	std::vector<std::string> out;
	for (const auto &[key, fn] : r.creators)
		if (key.first == kind)
			out.push_back(key.second);
	return out; // std::map keeps them sorted
}

Result<std::unique_ptr<Turntable>> createTurntable(const TurntableConfig &config)
{
	auto table = create<Turntable>(DeviceKind::Turntable, config);
	if (table)
		table.value()->setSettleNs(config.settleNs);
	return table;
}

Result<std::unique_ptr<Button>> createButton(const ButtonConfig &config)
{
	return create<Button>(DeviceKind::Button, config);
}

Result<std::unique_ptr<StatusLed>> createStatusLed(const StatusLedConfig &config)
{
	return create<StatusLed>(DeviceKind::StatusLed, config);
}

Result<std::unique_ptr<Camera>> createCamera(const CameraConfig &config)
{
	auto camera = create<Camera>(DeviceKind::Camera, config);
	if (camera)
		camera.value()->setConfiguredControls(config.controls);
	return camera;
}

Result<std::unique_ptr<Projector>> createProjector(const ProjectorConfig &config)
{
	return create<Projector>(DeviceKind::Projector, config);
}

} // namespace relicscan::drivers

#include "relicscan/drivers/drm/drm_backends.h"

#include "relicscan/drivers/drm/drm_device.h"
#include "relicscan/drivers/drm/drm_projector.h"

namespace relicscan::drivers {

std::vector<BackendEntry> drmBackends()
{
	using DeviceResult = Result<std::unique_ptr<Device>>;
	return {{DeviceKind::Projector, "drm", [](const DeviceUri &uri, const DeviceConfig &c) -> DeviceResult {
			 const auto *config = configAs<ProjectorConfig>(c);
			 if (!config)
				 return DeviceResult::failure(-EINVAL, "wrong config kind for drm");
			 if (uri.target.empty())
				 return DeviceResult::failure(-EINVAL, "drm needs a card: drm:/dev/dri/card0");
			 if (!config->mode.empty())
				 if (auto m = parseDisplayMode(config->mode); !m)
					 return DeviceResult::failure(m.error(), m.message());
			 return std::unique_ptr<Device>(
				 new DrmProjector(devicePath(uri.target, "/dev/dri/"), *config, makeLibdrmBackend()));
		 }}};
}

} // namespace relicscan::drivers

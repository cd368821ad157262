#include "relicscan/drivers/v4l2/v4l2_backends.h"

#include "relicscan/drivers/v4l2/v4l2_camera.h"

namespace relicscan::drivers {

std::vector<BackendEntry> v4l2Backends()
{
	using DeviceResult = Result<std::unique_ptr<Device>>;
	return {{DeviceKind::Camera, "v4l2", [](const DeviceUri &uri, const DeviceConfig &c) -> DeviceResult {
			 const auto *config = configAs<CameraConfig>(c);
			 if (!config)
				 return DeviceResult::failure(-EINVAL, "wrong config kind for v4l2");
			 if (uri.target.empty())
				 return DeviceResult::failure(-EINVAL, "v4l2 needs a node: v4l2:/dev/video0");
			 return std::unique_ptr<Device>(new V4l2Camera(devicePath(uri.target),
								       config->bufferCount, makeSystemV4l2Io()));
		 }}};
}

} // namespace relicscan::drivers

#include "relicscan/drivers/libcamera/libcamera_backends.h"

#include "relicscan/drivers/libcamera/libcamera_camera.h"
#include "relicscan/drivers/libcamera/libcamera_session.h"

namespace relicscan::drivers {

std::vector<BackendEntry> libcameraBackends()
{
	using DeviceResult = Result<std::unique_ptr<Device>>;
	return {{DeviceKind::Camera, "libcamera", [](const DeviceUri &uri, const DeviceConfig &c) -> DeviceResult {
			 const auto *config = configAs<CameraConfig>(c);
			 if (!config)
				 return DeviceResult::failure(-EINVAL, "wrong config kind for libcamera");
			 return std::unique_ptr<Device>(
				 new LibcameraCamera(uri.target, config->bufferCount, makeLibcameraSession()));
		 }}};
}

} // namespace relicscan::drivers

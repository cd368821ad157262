/* The libcamera module (librelicscan_libcamera.so): the session over libcamera 0.0.3, loaded by
 * libcamera_loader.cpp when a libcamera camera is first opened or listed, so that libcamera (and
 * the tracing library behind it) is not loaded by every command. */
#include <memory>

#include "relicscan/common/plugin.h"
#include "relicscan/drivers/libcamera/libcamera_session.h"

using namespace relicscan::drivers;

RELICSCAN_PLUGIN_EXPORT void relicscanMakeLibcameraSession(std::unique_ptr<LcBackend> *out)
{
	*out = makeLibcameraSession();
}

RELICSCAN_PLUGIN_EXPORT void relicscanListLibcameraCameras(Result<std::vector<LcCameraListing>> *out)
{
	*out = listLibcameraCameras();
}

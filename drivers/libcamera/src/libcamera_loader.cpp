/* makeLibcameraSession() and listLibcameraCameras() for the program: they load the libcamera
 * module on first use (see relicscan/common/plugin.h). Without the module a libcamera camera
 * fails to open with a message saying what is missing; nothing else is affected. */
#include <cerrno>

#include "relicscan/common/log.h"
#include "relicscan/common/plugin.h"
#include "relicscan/drivers/libcamera/libcamera_session.h"

namespace relicscan::drivers {

namespace {

/* Stands in for the session when the module cannot be loaded: every call fails with ELIBACC
 * ("cannot access a needed shared library") and the first says why. */
class UnavailableLcBackend : public LcBackend
{
public:
	explicit UnavailableLcBackend(std::string why) : why_(std::move(why)) {}
	int startManager() override
	{
		log::category("drivers")->error("libcamera: {}", why_);
		return -ELIBACC;
	}
	std::vector<LcCameraInfo> cameras() override { return {}; }
	int acquire(const std::string &) override { return -ELIBACC; }
	int streamOptions(std::vector<LcStreamOption> &) override { return -ELIBACC; }
	int configure(LcStreamConfig &) override { return -ELIBACC; }
	int start(const LcControls &) override { return -ELIBACC; }
	int queue(unsigned, const LcControls &) override { return -ELIBACC; }
	int waitCompletion(int, LcCompletion &) override { return -ELIBACC; }
	int stop() override { return 0; }
	void release() override {}
	int64_t nowNs() override { return 0; }

private:
	std::string why_;
};

} // namespace

std::unique_ptr<LcBackend> makeLibcameraSession()
{
	const PluginSymbol sym = pluginSymbol("libcamera", "relicscanMakeLibcameraSession");
	if (!sym.address)
		return std::make_unique<UnavailableLcBackend>(sym.error);
	std::unique_ptr<LcBackend> session;
	reinterpret_cast<void (*)(std::unique_ptr<LcBackend> *)>(sym.address)(&session);
	if (!session)
		return std::make_unique<UnavailableLcBackend>("the libcamera module made no session");
	return session;
}

Result<std::vector<LcCameraListing>> listLibcameraCameras()
{
	using R = Result<std::vector<LcCameraListing>>;
	const PluginSymbol sym = pluginSymbol("libcamera", "relicscanListLibcameraCameras");
	if (!sym.address)
		return R::failure(-ELIBACC, sym.error);
	R out = R::failure(-EIO, "the libcamera module listed nothing");
	reinterpret_cast<void (*)(R *)>(sym.address)(&out);
	return out;
}

} // namespace relicscan::drivers

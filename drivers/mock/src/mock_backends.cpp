#include "relicscan/drivers/mock/mock_backends.h"

#include "relicscan/drivers/mock/mock_button.h"
#include "relicscan/drivers/mock/mock_camera.h"
#include "relicscan/drivers/mock/mock_projector.h"
#include "relicscan/drivers/mock/mock_status_led.h"
#include "relicscan/drivers/mock/mock_turntable.h"

namespace relicscan::drivers {

namespace {

using DeviceResult = Result<std::unique_ptr<Device>>;

template<typename Make>
Creator mockCreator(Make make)
{
	return [make](const DeviceUri &uri, const DeviceConfig &config) -> DeviceResult {
		auto faults = parseMockFaults(uri.target);
		if (!faults)
			return DeviceResult::failure(faults.error(), faults.message());
		return make(*faults, config);
	};
}

} // namespace

std::vector<BackendEntry> mockBackends()
{
	std::vector<BackendEntry> entries;
	entries.push_back({DeviceKind::Turntable, "mock",
			   mockCreator([](const MockFaults &f, const DeviceConfig &c) -> DeviceResult {
				   const auto *config = configAs<TurntableConfig>(c);
				   if (!config)
					   return DeviceResult::failure(-EINVAL, "not a turntable config");
				   if (auto why = config->stepper.validate(); !why.empty())
					   return DeviceResult::failure(-EINVAL, why);
				   return std::unique_ptr<Device>(new MockTurntable(config->stepper, f));
			   })});
	entries.push_back({DeviceKind::Button, "mock",
			   mockCreator([](const MockFaults &f, const DeviceConfig &) -> DeviceResult {
				   return std::unique_ptr<Device>(new MockButton(f));
			   })});
	entries.push_back({DeviceKind::StatusLed, "mock",
			   mockCreator([](const MockFaults &f, const DeviceConfig &) -> DeviceResult {
				   return std::unique_ptr<Device>(new MockStatusLed(f));
			   })});
	entries.push_back({DeviceKind::Camera, "mock",
			   mockCreator([](const MockFaults &f, const DeviceConfig &) -> DeviceResult {
				   return std::unique_ptr<Device>(new MockCamera(f));
			   })});
	entries.push_back({DeviceKind::Projector, "mock",
			   mockCreator([](const MockFaults &f, const DeviceConfig &c) -> DeviceResult {
				   const auto *config = configAs<ProjectorConfig>(c);
				   DisplayMode mode{1920, 1080, 60.0, "1920x1080"};
				   if (config && !config->mode.empty()) {
					   auto parsed = parseDisplayMode(config->mode);
					   if (!parsed)
						   return DeviceResult::failure(parsed.error(), parsed.message());
					   mode = *parsed;
				   }
				   return std::unique_ptr<Device>(new MockProjector(mode, f));
			   })});
	return entries;
}

} // namespace relicscan::drivers

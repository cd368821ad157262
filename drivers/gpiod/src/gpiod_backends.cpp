#include "relicscan/drivers/gpiod/gpiod_backends.h"

#include "relicscan/drivers/gpiod/gpio_button.h"
#include "relicscan/drivers/gpiod/gpio_status_led.h"
#include "relicscan/drivers/gpiod/gpio_turntable.h"
#include "relicscan/drivers/gpiod/gpiod_chip.h"

namespace relicscan::drivers {

namespace {

using DeviceResult = Result<std::unique_ptr<Device>>;

template<typename Config, typename Make>
Creator gpiodCreator(Make make)
{
	return [make](const DeviceUri &uri, const DeviceConfig &c) -> DeviceResult {
		const auto *config = configAs<Config>(c);
		if (!config)
			return DeviceResult::failure(-EINVAL, "wrong config kind for gpiod");
		if (uri.target.empty())
			return DeviceResult::failure(-EINVAL, "gpiod needs a chip: gpiod:/dev/gpiochip0, "
							      "gpiod:0, gpiod:gpiochip0 or gpiod:<label>");
		/* The target as given: a path, a number, a name or a label (a label has no /dev/). */
		auto chip = openGpiodChip(uri.target);
		if (!chip)
			return DeviceResult::failure(chip.error(), chip.message());
		auto device = make(*config, std::move(chip.value()));
		if (!device)
			return DeviceResult::failure(device.error(), device.message());
		return DeviceResult(std::unique_ptr<Device>(device.value().release()));
	};
}

} // namespace

std::vector<BackendEntry> gpiodBackends()
{
	std::vector<BackendEntry> e;
	e.push_back({DeviceKind::Turntable, "gpiod",
		     gpiodCreator<TurntableConfig>([](const TurntableConfig &c, std::unique_ptr<GpioChip> chip) {
			     return GpioTurntable::create(c, std::move(chip), std::make_unique<MonotonicClock>());
		     })});
	e.push_back({DeviceKind::Button, "gpiod",
		     gpiodCreator<ButtonConfig>([](const ButtonConfig &c, std::unique_ptr<GpioChip> chip) {
			     return GpioButton::create(c, std::move(chip), std::make_unique<MonotonicClock>());
		     })});
	e.push_back({DeviceKind::StatusLed, "gpiod",
		     gpiodCreator<StatusLedConfig>([](const StatusLedConfig &c, std::unique_ptr<GpioChip> chip) {
			     return GpioStatusLed::create(c, std::move(chip));
		     })});
	return e;
}

} // namespace relicscan::drivers

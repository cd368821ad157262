#pragma once

#include <memory>

#include "relicscan/drivers/button.h"
#include "relicscan/drivers/button_debouncer.h"
#include "relicscan/drivers/driver_clock.h"
#include "relicscan/drivers/gpiod/gpio_chip.h"

namespace relicscan::drivers {

/* A push button on an edge-event input, debounced by ButtonDebouncer. */
class GpioButton : public Button
{
public:
	static Result<std::unique_ptr<GpioButton>> create(const ButtonConfig &config,
							  std::unique_ptr<GpioChip> chip,
							  std::unique_ptr<DriverClock> clock);
	~GpioButton() override;

	std::string description() const override;

protected:
	int doWaitEvent(int64_t timeoutNs, ButtonEvent &event) override;

private:
	GpioButton(const ButtonConfig &config, std::unique_ptr<GpioChip> chip,
		   std::unique_ptr<DriverClock> clock);

	ButtonConfig config_;
	std::unique_ptr<GpioChip> chip_;
	std::unique_ptr<DriverClock> clock_;
	ButtonDebouncer debouncer_;
	int handle_ = -1;
};

} // namespace relicscan::drivers

#pragma once

#include <memory>
#include <string>
#include <vector>

#include "relicscan/drivers/gpiod/gpio_chip.h"

namespace relicscan::drivers {

/*
 * libgpiod 1.6: opens a chip given by path ("/dev/gpiochip4"), number ("4"), name ("gpiochip4")
 * or label ("pinctrl-rp1": the Raspberry Pi 5's header, whose number changed across kernels).
 * -ENOENT (a label no chip has: the message lists the chips and their labels), -EACCES, -ENOTTY.
 */
Result<std::unique_ptr<GpioChip>> openGpiodChip(const std::string &path);

/* Every chip with its lines (hw-check). Empty with a reason when none can be read. */
Result<std::vector<GpioChipInfo>> listGpiodChips();

} // namespace relicscan::drivers

#pragma once

#include <memory>
#include <string>
#include <vector>

#include "relicscan/drivers/gpiod/gpio_chip.h"

namespace relicscan::drivers {

/* libgpiod 1.6: opens /dev/gpiochipN (or a chip name / label / number). -ENOENT, -EACCES... */
Result<std::unique_ptr<GpioChip>> openGpiodChip(const std::string &path);

/* Every chip with its lines (hw-check). Empty with a reason when none can be read. */
Result<std::vector<GpioChipInfo>> listGpiodChips();

} // namespace relicscan::drivers

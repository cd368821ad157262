#pragma once

#include <memory>
#include <string>

#include <spdlog/spdlog.h>

namespace relicscan::log {

/* One log category per module ("unfold", "cloud", "sl", "gpiod", "v4l2", ...), libcamera style.
 * All categories write to stderr; the level is shared and set once by the CLI. */
std::shared_ptr<spdlog::logger> category(const std::string &name);

/* Sets the level of every category, existing and future: "trace".."off". */
void setLevel(spdlog::level::level_enum level);

} // namespace relicscan::log

#include "relicscan/common/log.h"

#include <mutex>

#include <spdlog/sinks/stdout_color_sinks.h>

namespace relicscan::log {

namespace {

std::mutex gMutex;
spdlog::level::level_enum gLevel = spdlog::level::warn;

} // namespace

std::shared_ptr<spdlog::logger> category(const std::string &name)
{
	std::lock_guard lock(gMutex);
	if (auto existing = spdlog::get(name))
		return existing;
	auto logger = spdlog::stderr_color_mt(name);
	logger->set_level(gLevel);
	logger->set_pattern("%^[%L] %n: %v%$");
	return logger;
}

void setLevel(spdlog::level::level_enum level)
{
	std::lock_guard lock(gMutex);
	gLevel = level;
	spdlog::set_level(level);
}

} // namespace relicscan::log

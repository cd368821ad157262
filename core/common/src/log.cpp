#include "relicscan/common/log.h"
#include "relicscan/common/log_format.h"

#include <cstdio>
#include <cstdlib>
#include <mutex>

#include <sys/stat.h>

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>

namespace relicscan::log {

namespace {

std::mutex gMutex;
spdlog::level::level_enum gLevel = spdlog::level::warn;
Format gFormat = Format::Plain;

/* %* : the sd-daemon priority prefix of the message's level (<3> error ... <7> debug). */
class SdPrefix : public spdlog::custom_flag_formatter
{
public:
	void format(const spdlog::details::log_msg &msg, const std::tm &, spdlog::memory_buf_t &dest) override
	{
		static const char *kPrefix[] = {"<7>", "<7>", "<6>", "<4>", "<3>", "<2>", "<6>"};
		const char *p = kPrefix[static_cast<int>(msg.level) < 7 ? static_cast<int>(msg.level) : 6];
		dest.append(p, p + 3);
	}
	std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<SdPrefix>(); }
};

void applyFormat(spdlog::logger &logger)
{
	switch (gFormat) {
	case Format::Plain:
		logger.set_pattern("%^[%L] %n: %v%$");
		break;
	case Format::Timestamped:
		logger.set_pattern("%Y-%m-%d %H:%M:%S.%e %^[%L]%$ %n: %v");
		break;
	case Format::Journal: {
		auto f = std::make_unique<spdlog::pattern_formatter>();
		f->add_flag<SdPrefix>('*').set_pattern("%*%n: %v");
		logger.set_formatter(std::move(f));
		break;
	}
	}
}

} // namespace

std::shared_ptr<spdlog::logger> category(const std::string &name)
{
	std::lock_guard lock(gMutex);
	if (auto existing = spdlog::get(name))
		return existing;
	auto logger = spdlog::stderr_color_mt(name);
	logger->set_level(gLevel);
	applyFormat(*logger);
	return logger;
}

void setFormat(Format format)
{
	std::lock_guard lock(gMutex);
	gFormat = format;
	spdlog::apply_all([](const std::shared_ptr<spdlog::logger> &l) { applyFormat(*l); });
}

Format formatForStderr(Format otherwise)
{
	/* JOURNAL_STREAM is "device:inode" of the journal's stream; it counts only when stderr is it. */
	const char *js = std::getenv("JOURNAL_STREAM");
	if (!js)
		return otherwise;
	unsigned long long dev = 0, ino = 0;
	struct stat st{};
	if (std::sscanf(js, "%llu:%llu", &dev, &ino) == 2 && ::fstat(2, &st) == 0 &&
	    static_cast<unsigned long long>(st.st_dev) == dev && static_cast<unsigned long long>(st.st_ino) == ino)
		return Format::Journal;
	return otherwise;
}

void setLevel(spdlog::level::level_enum level)
{
	std::lock_guard lock(gMutex);
	gLevel = level;
	spdlog::set_level(level);
}

} // namespace relicscan::log

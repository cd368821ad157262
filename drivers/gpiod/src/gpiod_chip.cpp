/*
 * The only file that calls libgpiod (1.6, C++ bindings). A port to libgpiod 2 rewrites this file
 * and nothing else. The bindings throw std::system_error; every call is wrapped and turned into
 * a negative errno here, so no exception leaves this file.
 */
#include "relicscan/drivers/gpiod/gpiod_chip.h"

#include <algorithm>
#include <bitset>
#include <cerrno>
#include <chrono>
#include <filesystem>
#include <map>
#include <system_error>

#include <gpiod.hpp>

#include "relicscan/common/log.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("gpiod");
	return l;
}

int errnoOf(const std::exception &e)
{
	if (const auto *se = dynamic_cast<const std::system_error *>(&e)) {
		int v = se->code().value();
		return v > 0 ? -v : -EIO;
	}
	if (dynamic_cast<const std::out_of_range *>(&e))
		return -EINVAL;
	return -EIO;
}

std::bitset<32> flagsOf(const GpioLineConfig &line)
{
	std::bitset<32> flags;
	if (line.activeLow)
		flags |= gpiod::line_request::FLAG_ACTIVE_LOW;
	switch (line.bias) {
	case GpioBias::AsIs:
		break;
	case GpioBias::PullUp:
		flags |= gpiod::line_request::FLAG_BIAS_PULL_UP;
		break;
	case GpioBias::PullDown:
		flags |= gpiod::line_request::FLAG_BIAS_PULL_DOWN;
		break;
	case GpioBias::Disabled:
		flags |= gpiod::line_request::FLAG_BIAS_DISABLE;
		break;
	}
	return flags;
}

class GpiodChip : public GpioChip
{
public:
	GpiodChip(gpiod::chip chip, std::string path) : chip_(std::move(chip)), path_(std::move(path)) {}
	~GpiodChip() override
	{
		for (auto &[handle, line] : lines_)
			releaseLine(line);
	}

	std::string path() const override { return path_; }

	unsigned lineCount() const override
	{
		try {
			return chip_.num_lines();
		} catch (const std::exception &) {
			return 0;
		}
	}

	int requestOutput(const GpioLineConfig &config, bool initialActive, int &handle) override
	{
		return request(config, gpiod::line_request::DIRECTION_OUTPUT, initialActive, handle);
	}

	int requestInput(const GpioLineConfig &config, bool edgeEvents, int &handle) override
	{
		return request(config,
			       edgeEvents ? gpiod::line_request::EVENT_BOTH_EDGES
					  : gpiod::line_request::DIRECTION_INPUT,
			       false, handle);
	}

	int setValue(int handle, bool active) override
	{
		auto *line = find(handle);
		if (!line)
			return -EBADF;
		try {
			line->set_value(active ? 1 : 0);
			return 0;
		} catch (const std::exception &e) {
			return errnoOf(e);
		}
	}

	int getValue(int handle, bool &active) override
	{
		auto *line = find(handle);
		if (!line)
			return -EBADF;
		try {
			active = line->get_value() != 0;
			return 0;
		} catch (const std::exception &e) {
			return errnoOf(e);
		}
	}

	int waitEdge(int handle, int64_t timeoutNs, GpioEdgeEvent &event) override
	{
		auto *line = find(handle);
		if (!line)
			return -EBADF;
		try {
			if (!line->event_wait(std::chrono::nanoseconds(timeoutNs < 0 ? 0 : timeoutNs)))
				return -ETIMEDOUT;
			gpiod::line_event e = line->event_read();
			event.rising = e.event_type == gpiod::line_event::RISING_EDGE;
			event.timestampNs = e.timestamp.count();
			return 0;
		} catch (const std::exception &e) {
			return errnoOf(e);
		}
	}

	void release(int handle) override
	{
		auto it = lines_.find(handle);
		if (it == lines_.end())
			return;
		releaseLine(it->second);
		lines_.erase(it);
	}

private:
	int request(const GpioLineConfig &config, int type, bool initialActive, int &handle)
	{
		if (config.offset < 0)
			return -EINVAL;
		try {
			gpiod::line line = chip_.get_line(unsigned(config.offset));
			gpiod::line_request req;
			req.consumer = kGpioConsumer;
			req.request_type = type;
			req.flags = flagsOf(config);
			line.request(req, initialActive ? 1 : 0);
			handle = nextHandle_++;
			lines_.emplace(handle, std::move(line));
			logger()->debug("{}: line {} requested (type {}, active {})", path_, config.offset,
					type, config.activeLow ? "low" : "high");
			return 0;
		} catch (const std::exception &e) {
			logger()->debug("{}: line {}: {}", path_, config.offset, e.what());
			return errnoOf(e);
		}
	}

	gpiod::line *find(int handle)
	{
		auto it = lines_.find(handle);
		return it == lines_.end() ? nullptr : &it->second;
	}

	static void releaseLine(gpiod::line &line)
	{
		try {
			if (line.is_requested())
				line.release();
		} catch (const std::exception &) {
		}
	}

	gpiod::chip chip_;
	std::string path_;
	std::map<int, gpiod::line> lines_;
	int nextHandle_ = 1;
};

} // namespace

Result<std::unique_ptr<GpioChip>> openGpiodChip(const std::string &path)
{
	using R = Result<std::unique_ptr<GpioChip>>;
	try {
		gpiod::chip chip(path, gpiod::chip::OPEN_LOOKUP);
		if (!chip)
			return R::failure(-ENODEV, path + ": not a GPIO chip");
		return R(std::make_unique<GpiodChip>(std::move(chip), path));
	} catch (const std::exception &e) {
		int err = errnoOf(e);
		return R::failure(err, path + ": " + e.what());
	}
}

Result<std::vector<GpioChipInfo>> listGpiodChips()
{
	using R = Result<std::vector<GpioChipInfo>>;
	std::vector<GpioChipInfo> chips;
	std::error_code ec;
	std::vector<std::string> paths;
	for (const auto &entry : std::filesystem::directory_iterator("/dev", ec)) {
		const std::string name = entry.path().filename().string();
		if (name.rfind("gpiochip", 0) == 0)
			paths.push_back(entry.path().string());
	}
	if (ec)
		return R::failure(-ec.value(), "/dev: " + ec.message());
	std::sort(paths.begin(), paths.end());
	if (paths.empty())
		return R::failure(-ENOENT, "no /dev/gpiochip* (no GPIO controller, or gpio-cdev missing)");
	for (const auto &path : paths) {
		GpioChipInfo info;
		info.path = path;
		try {
			gpiod::chip chip(path, gpiod::chip::OPEN_BY_PATH);
			info.name = chip.name();
			info.label = chip.label();
			for (unsigned i = 0; i < chip.num_lines(); ++i) {
				gpiod::line line = chip.get_line(i);
				GpioLineInfo li;
				li.offset = i;
				li.name = line.name();
				li.consumer = line.consumer();
				li.output = line.direction() == gpiod::line::DIRECTION_OUTPUT;
				li.activeLow = line.active_state() == gpiod::line::ACTIVE_LOW;
				li.used = line.is_used();
				info.lines.push_back(std::move(li));
			}
		} catch (const std::exception &e) {
			info.label = std::string("(unreadable: ") + e.what() + ")";
		}
		chips.push_back(std::move(info));
	}
	return chips;
}

} // namespace relicscan::drivers

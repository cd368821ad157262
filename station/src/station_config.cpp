#include "station_config.h"

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <map>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include <arpa/inet.h>
#include <openssl/crypto.h>
#include <toml++/toml.h>

#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/log.h"
#include "relicscan/drivers/factory.h"

namespace relicscan::station {

namespace fs = std::filesystem;

namespace {

auto logger()
{
	return log::category("config");
}

const char *typeName(const toml::node &n)
{
	switch (n.type()) {
	case toml::node_type::string: return "a string";
	case toml::node_type::integer: return "an integer";
	case toml::node_type::floating_point: return "a floating-point number";
	case toml::node_type::boolean: return "a boolean";
	case toml::node_type::array: return "an array";
	case toml::node_type::table: return "a table";
	case toml::node_type::date: return "a date";
	case toml::node_type::time: return "a time";
	case toml::node_type::date_time: return "a date-time";
	default: return "nothing";
	}
}

std::string number(double v)
{
	char buf[64];
	std::snprintf(buf, sizeof buf, "%.10g", v);
	return buf;
}

std::string joined(const std::vector<std::string> &v)
{
	std::string s;
	for (const auto &x : v)
		s += (s.empty() ? "" : ", ") + x;
	return s;
}

/* One section of the file: the keys it may hold, typed getters that check range and record the
 * first error as "<file>: [section] key: reason". */
class Section
{
public:
	Section(const std::string &file, const toml::table &root, std::string name, std::vector<std::string> keys,
		std::string &error)
		: file_(file), name_(std::move(name)), keys_(std::move(keys)), error_(error)
	{
		if (const toml::node *n = root.get(name_))
			table_ = n->as_table();
		if (!table_)
			return;
		for (const auto &[k, v] : *table_) {
			(void)v;
			const std::string key(k.str());
			if (std::find(keys_.begin(), keys_.end(), key) == keys_.end()) {
				fail(key, "unknown key (known: " + joined(keys_) + ")");
				return;
			}
		}
	}

	bool ok() const { return error_.empty(); }

	void fail(const std::string &key, const std::string &why)
	{
		if (error_.empty())
			error_ = file_ + ": [" + name_ + "] " + key + ": " + why;
	}

	const toml::node *node(const char *key) const { return table_ ? table_->get(key) : nullptr; }
	bool has(const char *key) const { return node(key) != nullptr; }

	void integer(const char *key, int64_t lo, int64_t hi, int64_t &out)
	{
		const toml::node *n = node(key);
		if (!n || !ok())
			return;
		if (!n->is_integer())
			return fail(key, std::string("must be an integer, not ") + typeName(*n));
		const int64_t v = n->as_integer()->get();
		if (v < lo || v > hi)
			return fail(key, std::to_string(v) + " is out of range " + std::to_string(lo) + ".." +
						 std::to_string(hi));
		out = v;
	}
	void integer(const char *key, int lo, int hi, int &out)
	{
		int64_t v = out;
		integer(key, int64_t(lo), int64_t(hi), v);
		out = static_cast<int>(v);
	}
	/* An integer or a float; loOpen: the lower bound itself is refused (a speed > 0). */
	void real(const char *key, double lo, double hi, double &out, bool loOpen = false)
	{
		const toml::node *n = node(key);
		if (!n || !ok())
			return;
		double v = 0;
		if (n->is_integer())
			v = double(n->as_integer()->get());
		else if (n->is_floating_point())
			v = n->as_floating_point()->get();
		else
			return fail(key, std::string("must be a number, not ") + typeName(*n));
		const bool in = loOpen ? (v > lo && v <= hi) : (v >= lo && v <= hi);
		if (!in)
			return fail(key, number(v) + " is out of range " + (loOpen ? "(" : "") + number(lo) +
						 (loOpen ? ", " : "..") + number(hi) + (loOpen ? "]" : ""));
		out = v;
	}
	void boolean(const char *key, bool &out)
	{
		const toml::node *n = node(key);
		if (!n || !ok())
			return;
		if (!n->is_boolean())
			return fail(key, std::string("must be true or false, not ") + typeName(*n));
		out = n->as_boolean()->get();
	}
	/* Present: true and out set. */
	bool string(const char *key, std::string &out, size_t maxLen = 4096)
	{
		const toml::node *n = node(key);
		if (!n || !ok())
			return false;
		if (!n->is_string()) {
			fail(key, std::string("must be a string, not ") + typeName(*n));
			return false;
		}
		const std::string &v = n->as_string()->get();
		if (v.size() > maxLen) {
			fail(key, "is longer than " + std::to_string(maxLen) + " characters");
			return false;
		}
		for (char c : v)
			if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
				fail(key, "holds control characters");
				return false;
			}
		out = v;
		return true;
	}
	void path(const char *key, fs::path &out, bool required)
	{
		std::string s;
		if (!string(key, s))
			return;
		if (required && s.empty())
			return fail(key, "must not be empty");
		out = s;
	}
	void choice(const char *key, const std::vector<std::string> &names, std::string &out)
	{
		std::string s;
		if (!string(key, s))
			return;
		if (std::find(names.begin(), names.end(), s) == names.end())
			return fail(key, "'" + s + "' is not one of " + joined(names));
		out = s;
	}

private:
	const std::string &file_;
	std::string name_;
	std::vector<std::string> keys_;
	std::string &error_;
	const toml::table *table_ = nullptr;
};

const std::vector<std::string> kSections = {"http",   "storage",   "drivers", "turntable", "camera", "projector",
					    "button", "led",       "sim",     "scan",      "unfold", "calibration",
					    "station", "archive"};

/* "gpiod:CHIP" style checks of a [drivers] string: the scheme one of those allowed for the kind,
 * a target where the scheme needs one (needsTarget) and none where it must not have one. */
bool checkDevice(Section &s, const char *key, const std::string &text,
		 const std::map<std::string, int> &schemes, const std::string &expected)
{
	if (text.empty()) {
		s.fail(key, "must not be empty (expected " + expected + ")");
		return false;
	}
	auto uri = drivers::parseDeviceUri(text);
	if (!uri) {
		s.fail(key, uri.message() + " (expected " + expected + ")");
		return false;
	}
	auto it = schemes.find(uri->scheme);
	if (it == schemes.end()) {
		s.fail(key, "'" + text + "' is not " + expected);
		return false;
	}
	/* 1: a target is needed, 0: none allowed, -1: optional. */
	if ((it->second == 1 && uri->target.empty()) || (it->second == 0 && !uri->target.empty())) {
		s.fail(key, "'" + text + "' is not " + expected);
		return false;
	}
	return true;
}

/* button / led: "gpiod:CHIP:LINE" | "mock[:faults]" | "sim" | "none". */
bool lineDevice(Section &s, const char *key, const std::string &text, std::string &device, int &line, bool &wired)
{
	const std::string expected = "gpiod:CHIP:LINE, mock, sim or none";
	line = -1;
	wired = false;
	if (text == "none") {
		device = "none";
		return true;
	}
	if (text.rfind("gpiod:", 0) == 0) {
		const auto colon = text.rfind(':');
		const std::string chip = text.substr(0, colon);
		const std::string off = text.substr(colon + 1);
		if (colon < 6 || chip == "gpiod" || off.empty() || off.size() > 4 ||
		    !std::all_of(off.begin(), off.end(), [](char c) { return c >= '0' && c <= '9'; })) {
			s.fail(key, "'" + text + "' is not " + expected + " (LINE a number 0..4095)");
			return false;
		}
		const int v = std::stoi(off);
		if (v > 4095) {
			s.fail(key, "line " + off + " is out of range 0..4095");
			return false;
		}
		if (!checkDevice(s, key, chip, {{"gpiod", 1}}, expected))
			return false;
		device = chip;
		line = v;
		wired = true;
		return true;
	}
	if (!checkDevice(s, key, text, {{"mock", -1}, {"sim", 0}}, expected))
		return false;
	device = text;
	wired = true;
	return true;
}

std::string chipName(const std::string &device)
{
	std::string t = device.substr(device.find(':') + 1);
	if (t.rfind("/dev/", 0) == 0)
		t = t.substr(5);
	return t;
}

void checkExisting(Section &s, const char *key, const fs::path &p, bool folder)
{
	if (p.empty() || !s.ok())
		return;
	std::error_code ec;
	const auto st = fs::status(p, ec);
	if (ec || !fs::exists(st))
		return s.fail(key, p.string() + ": no such " + (folder ? "folder" : "file"));
	if (folder ? !fs::is_directory(st) : !fs::is_regular_file(st))
		return s.fail(key, p.string() + " is not a " + (folder ? "folder" : "regular file"));
}

const char *biasName(drivers::GpioBias b)
{
	switch (b) {
	case drivers::GpioBias::PullUp: return "pull-up";
	case drivers::GpioBias::PullDown: return "pull-down";
	case drivers::GpioBias::Disabled: return "disabled";
	default: return "as-is";
	}
}

/* A DNS label: what Avahi publishes and what names the station on a shared archive. */
bool isHostLabel(const std::string &s)
{
	if (s.empty() || s.size() > 63 || s.front() == '-' || s.back() == '-')
		return false;
	return std::all_of(s.begin(), s.end(), [](char ch) { return (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '-'; });
}

/* The machine's host name as a label (lower case, up to the first dot), else "relicscan". */
std::string hostLabel()
{
	char buf[256] = {};
	if (::gethostname(buf, sizeof buf - 1) != 0)
		return "relicscan";
	std::string h(buf);
	h = h.substr(0, h.find('.'));
	std::transform(h.begin(), h.end(), h.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
	return isHostLabel(h) ? h : "relicscan";
}

/* rclone's --bwlimit: "off" or a rate (a number with an optional B, K, M, G, T or P), or UP:DOWN. */
bool isBandwidth(const std::string &s)
{
	auto rate = [](const std::string &r) {
		if (r == "off")
			return true;
		size_t i = 0, digits = 0;
		while (i < r.size() && std::isdigit(static_cast<unsigned char>(r[i])))
			++i, ++digits;
		if (i < r.size() && r[i] == '.') {
			++i;
			while (i < r.size() && std::isdigit(static_cast<unsigned char>(r[i])))
				++i, ++digits;
		}
		if (digits == 0)
			return false;
		if (i < r.size() && std::strchr("bBkKmMgGtTpP", r[i]))
			++i;
		return i == r.size();
	};
	const auto colon = s.find(':');
	if (colon == std::string::npos)
		return rate(s);
	return rate(s.substr(0, colon)) && rate(s.substr(colon + 1));
}

/* rclone's "name:path": a remote's name (letters, digits, '_', '-', '.', ' ', not starting with
 * '-' or ' ') before the colon; the path without ".." segments. */
std::string remoteProblem(const std::string &remote)
{
	const auto colon = remote.find(':');
	if (colon == std::string::npos || colon == 0)
		return "'" + remote + "' is not rclone's name:path (a remote of rclone_config, a colon, a path)";
	const std::string name = remote.substr(0, colon), path = remote.substr(colon + 1);
	if (name.front() == '-' || name.front() == ' ' ||
	    !std::all_of(name.begin(), name.end(), [](unsigned char ch) { return std::isalnum(ch) || std::strchr("_-. ", ch); }))
		return "'" + name + "' is not a remote's name (letters, digits, _ - . and space)";
	for (size_t at = 0; at <= path.size();) {
		const size_t end = std::min(path.find('/', at), path.size());
		if (path.substr(at, end - at) == "..")
			return "the path '" + path + "' holds '..'";
		at = end + 1;
	}
	return {};
}

/* What the section parsers share: the file's tables, its name for the messages, the config they
 * fill and the first error (each Section records into it; a parser that leaves it set stops the
 * read there, so the error reported is the first one in the order the sections are read). */
struct ConfigParse {
	const toml::table &root;
	const std::string &file;
	StationConfig &config;
	std::string error;

	Section section(const char *name, std::vector<std::string> keys)
	{
		return Section(file, root, name, std::move(keys), error);
	}
};

/* Every top-level name is a known section, and a table. */
bool checkSections(ConfigParse &p)
{
	for (const auto &[k, v] : p.root) {
		const std::string key(k.str());
		if (std::find(kSections.begin(), kSections.end(), key) == kSections.end()) {
			p.error = p.file + ": " +
				  (v.is_table() ? "[" + key + "]: unknown section" : key + ": a key outside any section") +
				  " (known sections: " + joined(kSections) + ")";
			return false;
		}
		if (!v.is_table()) {
			p.error = p.file + ": [" + key + "]: must be a section, not " + typeName(v);
			return false;
		}
	}
	return true;
}

/* [http]: the address and port, the token, TLS (both files or neither) and the limits of a
 * connection. */
bool parseHttp(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("http", {"bind", "port", "token_file", "tls_cert", "tls_key", "web_root",
				       "max_connections_per_client", "timeout_s"});
	if (s.string("bind", c.http.bind)) {
		in6_addr a6;
		in_addr a4;
		if (c.http.bind != "localhost" && inet_pton(AF_INET, c.http.bind.c_str(), &a4) != 1 &&
		    inet_pton(AF_INET6, c.http.bind.c_str(), &a6) != 1)
			s.fail("bind", "'" + c.http.bind + "' is not an IPv4 or IPv6 address (or localhost)");
	}
	s.integer("port", 1, 65535, c.http.port);
	s.path("token_file", c.http.tokenFile, true);
	s.path("tls_cert", c.http.tlsCert, false);
	s.path("tls_key", c.http.tlsKey, false);
	s.path("web_root", c.http.webRoot, false);
	s.integer("max_connections_per_client", 1, 64, c.http.maxConnectionsPerClient);
	s.integer("timeout_s", 1, 600, c.http.timeoutS);
	if (s.ok() && c.http.tlsCert.empty() != c.http.tlsKey.empty())
		s.fail(c.http.tlsCert.empty() ? "tls_cert" : "tls_key",
		       "must be set when " + std::string(c.http.tlsCert.empty() ? "tls_key" : "tls_cert") +
			       " is (both or neither)");
	checkExisting(s, "tls_cert", c.http.tlsCert, false);
	checkExisting(s, "tls_key", c.http.tlsKey, false);
	checkExisting(s, "web_root", c.http.webRoot, true);
	return s.ok();
}

/* [storage]: where the scans live and the disk space they may take. */
bool parseStorage(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("storage", {"state_dir", "min_free_mb", "render_quota_mb", "free_archived"});
	s.path("state_dir", c.storage.stateDir, true);
	s.integer("min_free_mb", int64_t(0), int64_t(10'000'000), c.storage.minFreeMb);
	s.integer("render_quota_mb", int64_t(1), int64_t(10'000'000), c.storage.renderQuotaMb);
	s.boolean("free_archived", c.storage.freeArchived);
	return s.ok();
}

/* [drivers]: the device strings; the button's and the LED's also give their chip and line (the
 * sections after this one read them), which must not be the same line. */
bool parseDrivers(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("drivers", {"turntable", "camera", "projector", "button", "led"});
	auto &d = c.drivers;
	s.string("turntable", d.turntable, 256);
	if (s.ok())
		checkDevice(s, "turntable", d.turntable, {{"gpiod", 1}, {"mock", -1}, {"sim", 0}},
			    "gpiod:CHIP, mock[:faults] or sim");
	s.string("camera", d.camera, 256);
	if (s.ok())
		checkDevice(s, "camera", d.camera, {{"v4l2", 1}, {"libcamera", 1}, {"mock", -1}, {"sim", 0}},
			    "v4l2:/dev/videoN, libcamera:N, mock or sim");
	s.string("projector", d.projector, 256);
	if (s.ok())
		checkDevice(s, "projector", d.projector, {{"drm", 1}, {"mock", -1}, {"sim", 0}},
			    "drm:/dev/dri/cardN, mock or sim");
	s.string("button", d.button, 256);
	if (s.ok())
		lineDevice(s, "button", d.button, c.button.device, c.button.line.offset, c.buttonWired);
	s.string("led", d.led, 256);
	if (s.ok())
		lineDevice(s, "led", d.led, c.led.device, c.led.line.offset, c.ledWired);
	if (s.ok() && c.buttonWired && c.ledWired && c.button.line.wired() && c.button.device == c.led.device &&
	    c.button.line.offset == c.led.line.offset)
		s.fail("led", "line " + std::to_string(c.led.line.offset) + " is the button's line");
	return s.ok();
}

/* A gpiod turntable's lines: step and dir set, no two the same, and none the button's or the
 * LED's when they are on the table's chip. */
void checkTurntableLines(Section &s, const StationConfig &c)
{
	const drivers::TurntableConfig &t = c.turntable;
	if (!t.step.wired())
		s.fail("step_line", "must be set when [drivers] turntable is gpiod");
	else if (!t.dir.wired())
		s.fail("dir_line", "must be set when [drivers] turntable is gpiod");
	const std::pair<const char *, int> lines[] = {{"step_line", t.step.offset},
						       {"dir_line", t.dir.offset},
						       {"enable_line", t.enable.offset},
						       {"home_line", t.home.offset}};
	for (size_t i = 0; i < 4 && s.ok(); ++i)
		for (size_t j = 0; j < i && s.ok(); ++j)
			if (lines[i].second >= 0 && lines[i].second == lines[j].second)
				s.fail(lines[i].first, std::to_string(lines[i].second) + " is also " + lines[j].first);
	/* The button and the LED on the same chip must not take the table's lines. */
	const std::pair<const char *, const drivers::GpioLineConfig *> others[] = {{"button", &c.button.line},
										    {"led", &c.led.line}};
	for (const auto &[name, line] : others) {
		const std::string &dev = std::string(name) == "button" ? c.button.device : c.led.device;
		if (!s.ok() || !line->wired() || dev.rfind("gpiod:", 0) != 0 || chipName(dev) != chipName(t.device))
			continue;
		for (const auto &[lname, off] : lines)
			if (off == line->offset)
				s.fail(lname, std::to_string(off) + " is also the " + name + "'s line");
	}
}

/* [turntable]: the lines, the stepper's geometry and motion, the move's timing. */
bool parseTurntable(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("turntable",
			      {"step_line", "dir_line", "enable_line", "home_line", "dir_active_low", "enable_active_low",
			       "home_active_low", "microsteps", "full_steps_per_rev", "gear_ratio", "max_speed_deg_s",
			       "accel_deg_s2", "home_speed_deg_s", "home_offset_deg", "realtime", "settle_ms",
			       "step_late_limit_us", "step_pulse_us"});
	auto &t = c.turntable;
	auto &st = t.stepper;
	t.device = c.drivers.turntable;
	s.integer("step_line", -1, 4095, t.step.offset);
	s.integer("dir_line", -1, 4095, t.dir.offset);
	s.integer("enable_line", -1, 4095, t.enable.offset);
	s.integer("home_line", -1, 4095, t.home.offset);
	s.boolean("dir_active_low", t.dir.activeLow);
	s.boolean("enable_active_low", t.enable.activeLow);
	s.boolean("home_active_low", t.home.activeLow);
	s.integer("microsteps", 1, 256, st.microsteps);
	s.integer("full_steps_per_rev", 1, 100'000, st.fullStepsPerRev);
	s.real("gear_ratio", 0.0, 1000.0, st.gearRatio, true);
	s.real("max_speed_deg_s", 0.0, 3600.0, st.maxSpeedDegS, true);
	s.real("accel_deg_s2", 0.0, 100'000.0, st.accelDegS2, true);
	s.real("home_speed_deg_s", 0.0, 3600.0, st.homeSpeedDegS, true);
	s.real("home_offset_deg", -360.0, 360.0, st.homeOffsetDeg);
	s.boolean("realtime", t.realtime);
	/* The move's timing: the plate's settle time after a move (hw-check measures it), the
	 * lateness that fails a move (0: none), the STEP pulse's high time. */
	double settleMs = double(t.settleNs) / 1e6;
	s.real("settle_ms", 0.0, 10'000.0, settleMs);
	t.settleNs = int64_t(std::llround(settleMs * 1e6));
	int64_t lateUs = t.stepLateLimitNs / 1000;
	s.integer("step_late_limit_us", 0, 1'000'000, lateUs);
	t.stepLateLimitNs = lateUs * 1000;
	double pulseUs = t.stepPulseNs / 1000.0;
	s.real("step_pulse_us", 0.1, 1000.0, pulseUs);
	t.stepPulseNs = int(std::lround(pulseUs * 1000.0));
	/* A real-time stepping thread also locks what it touches (stack, code, data: about 150 KiB,
	 * within the unit's LimitMEMLOCK=8M): a page fault on it would be a late step. */
	t.lockMemory = t.realtime;
	if (s.ok() && (st.microsteps & (st.microsteps - 1)) != 0)
		s.fail("microsteps", std::to_string(st.microsteps) + " is not a power of two (1, 2, 4 .. 256)");
	if (s.ok()) {
		const double exact = double(st.fullStepsPerRev) * st.microsteps * st.gearRatio;
		if (std::abs(exact - std::round(exact)) > 1e-6)
			s.fail("gear_ratio", "full_steps_per_rev * microsteps * gear_ratio = " + number(exact) +
						     " is not a whole number of microsteps");
	}
	if (s.ok() && st.homeSpeedDegS > st.maxSpeedDegS)
		s.fail("home_speed_deg_s",
		       number(st.homeSpeedDegS) + " is above max_speed_deg_s (" + number(st.maxSpeedDegS) + ")");
	if (s.ok() && t.device.rfind("gpiod", 0) == 0)
		checkTurntableLines(s, c);
	if (s.ok()) {
		if (std::string why = st.validate(); !why.empty())
			s.fail("stepper", why);
	}
	return s.ok();
}

/* [camera]: the format, and the exposure ("auto": metered per relic by the scan), gain and white
 * balance the camera is given when it opens. */
bool parseCamera(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("camera", {"width", "height", "pixel_format", "fps", "exposure", "exposure_us", "gain",
					 "white_balance_k"});
	auto &cam = c.camera;
	cam.device = c.drivers.camera;
	int w = int(cam.format.width), h = int(cam.format.height);
	s.integer("width", 16, 16384, w);
	s.integer("height", 16, 16384, h);
	cam.format.width = uint32_t(w);
	cam.format.height = uint32_t(h);
	std::string pf = cam.format.format == drivers::PixelFormat::Rgb8 ? "rgb8" : "grey8";
	s.choice("pixel_format", {"rgb8", "grey8"}, pf);
	cam.format.format = pf == "rgb8" ? drivers::PixelFormat::Rgb8 : drivers::PixelFormat::Grey8;
	s.real("fps", 0.0, 1000.0, cam.format.fps, true);
	double exposure = 0, gain = 0;
	s.real("exposure_us", 0.0, 10'000'000.0, exposure);
	if (s.ok() && s.has("exposure")) {
		/* "auto" (metered per relic) or microseconds; exposure_us is the older spelling. */
		const toml::node *n = s.node("exposure");
		if (s.has("exposure_us"))
			s.fail("exposure", "is given with exposure_us too: give one (exposure = \"auto\" or microseconds)");
		else if (n->is_string() && n->value<std::string>() == "auto")
			exposure = 0;
		else if (n->is_number())
			s.real("exposure", 1.0, 10'000'000.0, exposure);
		else
			s.fail("exposure", "must be \"auto\" or microseconds (1..10000000)");
	}
	c.scan.meterExposure = exposure <= 0;
	s.real("gain", 0.0, 1000.0, gain);
	if (exposure > 0)
		cam.controls.exposureUs = exposure;
	if (gain > 0)
		cam.controls.analogueGain = gain;
	/* A fixed white balance (colour temperature), 0: automatic. */
	double wb = 0;
	s.real("white_balance_k", 0.0, 20'000.0, wb);
	if (s.ok() && wb > 0 && wb < 1000)
		s.fail("white_balance_k", number(wb) + " is not 0 (automatic) or 1000..20000");
	if (wb > 0)
		cam.controls.whiteBalanceK = wb;
	return s.ok();
}

/* [projector]: the display's connector and mode (empty: the display's own). */
bool parseProjector(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("projector", {"connector", "mode"});
	auto &pc = c.projector;
	pc.device = c.drivers.projector;
	if (s.string("connector", pc.connector, 64) &&
	    !std::all_of(pc.connector.begin(), pc.connector.end(),
			 [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_'; }))
		s.fail("connector", "'" + pc.connector + "' is not a connector name (HDMI-A-1, DSI-1, ...)");
	if (s.string("mode", pc.mode, 64) && !pc.mode.empty()) {
		if (auto m = drivers::parseDisplayMode(pc.mode); !m)
			s.fail("mode", m.message());
	}
	return s.ok();
}

/* [button]: its line's polarity and bias, the long press and the debounce (below it). */
bool parseButton(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("button", {"active_low", "bias", "long_press_ms", "debounce_ms"});
	auto &b = c.button;
	b.longPressMs = 2000.0;
	s.boolean("active_low", b.line.activeLow);
	std::string bias = biasName(b.line.bias);
	s.choice("bias", {"as-is", "pull-up", "pull-down", "disabled"}, bias);
	b.line.bias = bias == "pull-up"     ? drivers::GpioBias::PullUp
		      : bias == "pull-down" ? drivers::GpioBias::PullDown
		      : bias == "disabled"  ? drivers::GpioBias::Disabled
					    : drivers::GpioBias::AsIs;
	s.real("long_press_ms", 100.0, 60'000.0, b.longPressMs);
	s.real("debounce_ms", 0.0, 1000.0, b.debounceMs);
	if (s.ok() && b.debounceMs >= b.longPressMs)
		s.fail("debounce_ms", number(b.debounceMs) + " is not below long_press_ms (" + number(b.longPressMs) + ")");
	return s.ok();
}

/* [led]: its line's polarity. */
bool parseLed(ConfigParse &p)
{
	Section s = p.section("led", {"active_low"});
	s.boolean("active_low", p.config.led.line.activeLow);
	return s.ok();
}

/* [sim]: the virtual rig's scene file (empty: the built-in one). */
bool parseSim(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("sim", {"scene"});
	s.path("scene", c.sim.scene, false);
	checkExisting(s, "scene", c.sim.scene, false);
	return s.ok();
}

/* [scan]: the views, the merge's voxel and ICP, and the exposures per view (hdr). */
bool parseScan(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("scan", {"views", "voxel_mm", "icp", "hdr"});
	s.integer("views", 1, 360, c.scan.views);
	s.real("voxel_mm", 0.0, 10.0, c.scan.voxelMm);
	s.boolean("icp", c.scan.icp);
	if (const toml::node *n = s.node("hdr"); n && s.ok()) {
		const std::string v = n->is_integer() ? std::to_string(n->value<int64_t>().value_or(0))
						      : n->value<std::string>().value_or("?");
		if (v == "auto")
			c.scan.hdr = sl::HdrMode::Auto;
		else if (v == "off")
			c.scan.hdr = sl::HdrMode::Off;
		else if (v == "2")
			c.scan.hdr = sl::HdrMode::Two;
		else if (v == "3")
			c.scan.hdr = sl::HdrMode::Three;
		else
			s.fail("hdr", "must be \"auto\", \"off\", 2 or 3 (exposures per view)");
	}
	return s.ok();
}

/* [unfold]: the development's grid. */
bool parseUnfold(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("unfold", {"rows", "cols"});
	s.integer("rows", 1, 1000, c.unfold.rows);
	s.integer("cols", 3, 3600, c.unfold.cols);
	return s.ok();
}

/* [calibration]: the printed board (its inner corners, square and lift above the plate). */
bool parseCalibration(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("calibration", {"board_cols", "board_rows", "square_mm", "lift_mm"});
	s.integer("board_cols", 3, 50, c.calibration.boardCols);
	s.integer("board_rows", 3, 50, c.calibration.boardRows);
	s.real("square_mm", 1.0, 200.0, c.calibration.squareMm);
	s.real("lift_mm", 0.0, 200.0, c.calibration.liftMm);
	return s.ok();
}

/* [station]: the station's name (empty: the host's) and its Avahi service file. */
bool parseStation(ConfigParse &p)
{
	StationConfig &c = p.config;
	Section s = p.section("station", {"name", "avahi_service"});
	if (s.string("name", c.host.name, 63) && !c.host.name.empty() && !isHostLabel(c.host.name))
		s.fail("name", "'" + c.host.name + "' is not a host name (a-z, 0-9 and '-', 1..63 characters)");
	s.path("avahi_service", c.host.avahiService, false);
	if (!s.ok())
		return false;
	if (c.host.name.empty())
		c.host.name = hostLabel();
	return true;
}

/* [archive]: the rclone remote the scans are copied to, its config, bandwidth and backoff; when
 * enabled, the remote and an existing rclone config are required. */
bool parseArchive(ConfigParse &p)
{
	Section s = p.section("archive", {"enabled", "remote", "rclone_config", "bwlimit", "source_organization",
					  "retry_min_s", "retry_max_s"});
	auto &a = p.config.archive;
	s.boolean("enabled", a.enabled);
	if (s.string("remote", a.remote, 1024) && !a.remote.empty())
		if (std::string why = remoteProblem(a.remote); !why.empty())
			s.fail("remote", why);
	s.path("rclone_config", a.rcloneConfig, false);
	if (s.string("bwlimit", a.bwlimit, 64) && !isBandwidth(a.bwlimit))
		s.fail("bwlimit", "'" + a.bwlimit + "' is not rclone's --bwlimit (off, 512k, 1M, 10M:off, ...)");
	s.string("source_organization", a.sourceOrganization, 256);
	s.integer("retry_min_s", 1, 3600, a.retryMinS);
	s.integer("retry_max_s", 1, 86400, a.retryMaxS);
	if (s.ok() && a.retryMaxS < a.retryMinS)
		s.fail("retry_max_s", std::to_string(a.retryMaxS) + " is below retry_min_s (" + std::to_string(a.retryMinS) + ")");
	if (s.ok() && a.enabled && a.remote.empty())
		s.fail("remote", "must be set when enabled = true");
	if (s.ok() && a.enabled && a.rcloneConfig.empty())
		s.fail("rclone_config", "must be set when enabled = true");
	if (a.enabled)
		checkExisting(s, "rclone_config", a.rcloneConfig, false);
	return s.ok();
}

/* The sections in the order they are read (a later one reads what an earlier one filled: the
 * device sections take [drivers]' strings, [turntable] the button's and the LED's lines); the
 * first that fails ends the read with its error. */
StationConfigResult parseTable(const toml::table &root, const std::string &file)
{
	StationConfigResult r;
	ConfigParse p{root, file, r.config, {}};
	const bool ok = checkSections(p) && parseHttp(p) && parseStorage(p) && parseDrivers(p) && parseTurntable(p) &&
			parseCamera(p) && parseProjector(p) && parseButton(p) && parseLed(p) && parseSim(p) &&
			parseScan(p) && parseUnfold(p) && parseCalibration(p) && parseStation(p) && parseArchive(p);
	if (!ok)
		r.status = {StatusCode::InvalidArgument, p.error};
	return r;
}

std::string toHex(const unsigned char *p, size_t n)
{
	static const char kDigits[] = "0123456789abcdef";
	std::string s(2 * n, '0');
	for (size_t i = 0; i < n; ++i) {
		s[2 * i] = kDigits[p[i] >> 4];
		s[2 * i + 1] = kDigits[p[i] & 15];
	}
	return s;
}

Status ioError(const std::string &what, const fs::path &p, int err)
{
	return {StatusCode::IoError, what + " " + p.string() + ": " + std::strerror(err)};
}

/* Creates the missing folders of p, each 0700. */
Status makeFolders(const fs::path &p)
{
	if (p.empty())
		return {};
	struct stat st;
	if (::stat(p.c_str(), &st) == 0)
		return S_ISDIR(st.st_mode) ? Status{}
					   : Status{StatusCode::IoError, p.string() + " exists and is not a folder"};
	if (Status s = makeFolders(p.parent_path()); !s.ok())
		return s;
	if (::mkdir(p.c_str(), 0700) < 0 && errno != EEXIST)
		return ioError("cannot create folder", p, errno);
	return fsyncPath(p.parent_path().empty() ? fs::path(".") : p.parent_path());
}

} // namespace

bool StationConfig::onVirtualRig() const
{
	return drivers.turntable == "sim" && drivers.camera == "sim" && drivers.projector == "sim";
}

StationConfigResult parseStationConfig(std::string_view text, const std::string &sourceName)
{
	toml::table root;
	try {
		root = toml::parse(text, sourceName);
	} catch (const toml::parse_error &e) {
		StationConfigResult r;
		const auto &where = e.source().begin;
		r.status = {StatusCode::InvalidArgument, sourceName + ":" + std::to_string(where.line) + ":" +
								 std::to_string(where.column) + ": " +
								 std::string(e.description())};
		return r;
	}
	return parseTable(root, sourceName);
}

StationConfigResult loadStationConfig(const fs::path &path)
{
	StationConfigResult r;
	std::error_code ec;
	if (!fs::exists(path, ec)) {
		r.status = {StatusCode::NotFound, path.string() + ": no such file"};
		return r;
	}
	FILE *f = std::fopen(path.c_str(), "rb");
	if (!f) {
		r.status = ioError("cannot read", path, errno);
		return r;
	}
	std::string text;
	char buf[8192];
	size_t n;
	while ((n = std::fread(buf, 1, sizeof buf, f)) > 0 && text.size() < (size_t(1) << 20))
		text.append(buf, n);
	const bool bad = std::ferror(f);
	std::fclose(f);
	if (bad) {
		r.status = {StatusCode::IoError, "cannot read " + path.string()};
		return r;
	}
	if (text.size() >= (size_t(1) << 20)) {
		r.status = {StatusCode::InvalidArgument, path.string() + ": larger than 1 MiB"};
		return r;
	}
	r = parseStationConfig(text, path.string());
	r.config.source = path;
	return r;
}

nlohmann::json stationConfigJson(const StationConfig &c)
{
	using nlohmann::json;
	auto lineJson = [](int offset) { return offset; };
	const auto &t = c.turntable;
	return json{
		{"http",
		 {{"bind", c.http.bind},
		  {"port", c.http.port},
		  {"token_file", c.http.tokenFile.string()},
		  {"tls_cert", c.http.tlsCert.string()},
		  {"tls_key", c.http.tlsKey.string()},
		  {"web_root", c.http.webRoot.string()},
		  {"max_connections_per_client", c.http.maxConnectionsPerClient},
		  {"timeout_s", c.http.timeoutS}}},
		{"storage", {{"state_dir", c.storage.stateDir.string()}, {"min_free_mb", c.storage.minFreeMb},
			     {"render_quota_mb", c.storage.renderQuotaMb}, {"free_archived", c.storage.freeArchived}}},
		{"station", {{"name", c.host.name}, {"avahi_service", c.host.avahiService.string()}}},
		{"archive",
		 {{"enabled", c.archive.enabled},
		  {"remote", c.archive.remote},
		  {"rclone_config", c.archive.rcloneConfig.string()},
		  {"bwlimit", c.archive.bwlimit},
		  {"source_organization", c.archive.sourceOrganization},
		  {"retry_min_s", c.archive.retryMinS},
		  {"retry_max_s", c.archive.retryMaxS}}},
		{"drivers",
		 {{"turntable", c.drivers.turntable},
		  {"camera", c.drivers.camera},
		  {"projector", c.drivers.projector},
		  {"button", c.drivers.button},
		  {"led", c.drivers.led}}},
		{"turntable",
		 {{"step_line", lineJson(t.step.offset)},
		  {"dir_line", lineJson(t.dir.offset)},
		  {"enable_line", lineJson(t.enable.offset)},
		  {"home_line", lineJson(t.home.offset)},
		  {"dir_active_low", t.dir.activeLow},
		  {"enable_active_low", t.enable.activeLow},
		  {"home_active_low", t.home.activeLow},
		  {"microsteps", t.stepper.microsteps},
		  {"full_steps_per_rev", t.stepper.fullStepsPerRev},
		  {"gear_ratio", t.stepper.gearRatio},
		  {"max_speed_deg_s", t.stepper.maxSpeedDegS},
		  {"accel_deg_s2", t.stepper.accelDegS2},
		  {"home_speed_deg_s", t.stepper.homeSpeedDegS},
		  {"home_offset_deg", t.stepper.homeOffsetDeg},
		  {"realtime", t.realtime},
		  {"settle_ms", double(t.settleNs) / 1e6},
		  {"step_late_limit_us", t.stepLateLimitNs / 1000},
		  {"step_pulse_us", t.stepPulseNs / 1000.0}}},
		{"camera",
		 {{"width", c.camera.format.width},
		  {"height", c.camera.format.height},
		  {"pixel_format", c.camera.format.format == drivers::PixelFormat::Rgb8 ? "rgb8" : "grey8"},
		  {"fps", c.camera.format.fps},
		  {"exposure", c.scan.meterExposure ? nlohmann::json("auto")
						    : nlohmann::json(c.camera.controls.exposureUs.value_or(0.0))},
		  {"white_balance_k", c.camera.controls.whiteBalanceK.value_or(0.0)},
		  {"gain", c.camera.controls.analogueGain.value_or(0.0)}}},
		{"projector", {{"connector", c.projector.connector}, {"mode", c.projector.mode}}},
		{"button",
		 {{"active_low", c.button.line.activeLow},
		  {"bias", biasName(c.button.line.bias)},
		  {"long_press_ms", c.button.longPressMs},
		  {"debounce_ms", c.button.debounceMs}}},
		{"led", {{"active_low", c.led.line.activeLow}}},
		{"sim", {{"scene", c.sim.scene.string()}}},
		{"scan",
		 {{"views", c.scan.views},
		  {"voxel_mm", c.scan.voxelMm},
		  {"icp", c.scan.icp},
		  {"hdr", c.scan.hdr == sl::HdrMode::Two	 ? nlohmann::json(2)
			  : c.scan.hdr == sl::HdrMode::Three ? nlohmann::json(3)
							     : nlohmann::json(sl::hdrModeName(c.scan.hdr))}}},
		{"unfold", {{"rows", c.unfold.rows}, {"cols", c.unfold.cols}}},
		{"calibration",
		 {{"board_cols", c.calibration.boardCols},
		  {"board_rows", c.calibration.boardRows},
		  {"square_mm", c.calibration.squareMm},
		  {"lift_mm", c.calibration.liftMm}}},
	};
}

TokenResult readToken(const fs::path &file)
{
	TokenResult r;
	const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY);
	if (fd < 0) {
		const int err = errno;
		r.status = err == ENOENT ? Status{StatusCode::NotFound, "token file " + file.string() +
										" does not exist (the daemon makes it at its first start)"}
					 : ioError("cannot read token file", file, err);
		return r;
	}
	struct stat st;
	if (::fstat(fd, &st) < 0) {
		r.status = ioError("cannot stat token file", file, errno);
		::close(fd);
		return r;
	}
	if (!S_ISREG(st.st_mode)) {
		::close(fd);
		r.status = {StatusCode::InvalidArgument, "token file " + file.string() + " is not a regular file"};
		return r;
	}
	if (st.st_mode & 077) {
		::close(fd);
		char mode[8];
		std::snprintf(mode, sizeof mode, "%04o", unsigned(st.st_mode & 07777));
		r.status = {StatusCode::InvalidArgument, "token file " + file.string() + " is open to group or others (mode " +
								 mode + "); chmod 600 " + file.string()};
		return r;
	}
	if (st.st_size > 4096) {
		::close(fd);
		r.status = {StatusCode::InvalidArgument, "token file " + file.string() + " is larger than 4096 bytes"};
		return r;
	}
	std::string text(size_t(st.st_size), '\0');
	size_t got = 0;
	while (got < text.size()) {
		const ssize_t n = ::read(fd, text.data() + got, text.size() - got);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0)
			break;
		got += size_t(n);
	}
	::close(fd);
	text.resize(got);
	while (!text.empty() && (text.back() == '\n' || text.back() == '\r' || text.back() == ' ' || text.back() == '\t'))
		text.pop_back();
	if (text.empty()) {
		r.status = {StatusCode::InvalidArgument, "token file " + file.string() + " is empty"};
		return r;
	}
	if (text.size() < 32) {
		r.status = {StatusCode::InvalidArgument,
			    "token file " + file.string() + " holds fewer than 32 characters (" + std::to_string(text.size()) + ")"};
		return r;
	}
	for (char ch : text)
		if (ch <= ' ' || ch > '~') {
			r.status = {StatusCode::InvalidArgument,
				    "token file " + file.string() + " holds characters other than printable ASCII"};
			return r;
		}
	r.token = std::move(text);
	return r;
}

TokenResult loadOrCreateToken(const fs::path &file)
{
	TokenResult r = readToken(file);
	if (r.status.code() != StatusCode::NotFound)
		return r;
	r = {};
	const fs::path folder = file.parent_path().empty() ? fs::path(".") : file.parent_path();
	if (Status s = makeFolders(folder); !s.ok()) {
		r.status = s;
		return r;
	}
	unsigned char bytes[36]; // 32 for the token, 4 for the temporary file's name
	size_t got = 0;
	while (got < sizeof bytes) {
		const ssize_t n = ::getrandom(bytes + got, sizeof bytes - got, 0);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0) {
			r.status = ioError("getrandom for", file, errno);
			return r;
		}
		got += size_t(n);
	}
	const std::string token = toHex(bytes, 32);
	fs::path tmp = file;
	tmp += ".tmp-" + std::to_string(::getpid()) + "-" + toHex(bytes + 32, 4);
	OPENSSL_cleanse(bytes, sizeof bytes);
	const std::string content = token + "\n";

	const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0600);
	if (fd < 0) {
		r.status = ioError("cannot create", tmp, errno);
		return r;
	}
	Status s;
	if (::fchmod(fd, 0600) < 0)
		s = ioError("cannot chmod", tmp, errno);
	size_t done = 0;
	while (s.ok() && done < content.size()) {
		const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0)
			s = ioError("cannot write", tmp, errno);
		else
			done += size_t(n);
	}
	if (s.ok() && ::fsync(fd) < 0)
		s = ioError("cannot fsync", tmp, errno);
	::close(fd);
	if (s.ok() && ::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, file.c_str(), RENAME_NOREPLACE) < 0) {
		const int err = errno;
		::unlink(tmp.c_str());
		if (err == EEXIST) // another process made it first: that one counts
			return readToken(file);
		s = ioError("cannot rename into", file, err);
	}
	if (!s.ok()) {
		::unlink(tmp.c_str());
		r.status = s;
		return r;
	}
	if (Status fs = fsyncPath(folder); !fs.ok()) {
		r.status = fs;
		return r;
	}
	logger()->info("made a new API token in {} (relicscan token prints it)", file.string());
	r.token = token;
	r.created = true;
	return r;
}

bool tokensEqual(std::string_view a, std::string_view b)
{
	if (a.size() != b.size())
		return false;
	return CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

} // namespace relicscan::station

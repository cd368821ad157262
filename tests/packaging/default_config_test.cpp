/* The default config the package installs (systemd/station.toml, /etc/relicscan/station.toml):
 * read by the daemon's own checker it is accepted, it holds every key the checker knows with the
 * checker's default (as an empty file gives them), and each commented real-hardware string of
 * [drivers] is accepted once uncommented. */
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <toml++/toml.h>

#include "station_config.h"

using namespace relicscan::station;

namespace {

const std::string kDefaultConfig = RELICSCAN_DEFAULT_CONFIG;

std::string readFile(const std::string &path)
{
	std::ifstream in(path, std::ios::binary);
	std::stringstream ss;
	ss << in.rdbuf();
	return ss.str();
}

} // namespace

TEST(DefaultConfig, AcceptedByTheCheckerWithEveryDefault)
{
	const StationConfigResult r = loadStationConfig(kDefaultConfig);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const StationConfigResult defaults = parseStationConfig("", "empty.toml");
	ASSERT_TRUE(defaults.status.ok()) << defaults.status.message();
	// Same section and key names as the file; the values as the checker fills them.
	EXPECT_EQ(stationConfigJson(r.config), stationConfigJson(defaults.config))
		<< "file:     " << stationConfigJson(r.config).dump() << "\ndefaults: " << stationConfigJson(defaults.config).dump();
	EXPECT_TRUE(r.config.onVirtualRig());
	EXPECT_FALSE(r.config.buttonWired);
	EXPECT_FALSE(r.config.ledWired);
	// What the unit and the package assume.
	EXPECT_EQ(r.config.http.bind, "0.0.0.0");
	EXPECT_EQ(r.config.http.port, 8080);
	EXPECT_EQ(r.config.storage.stateDir, "/var/lib/relicscan");
	EXPECT_EQ(r.config.http.tokenFile, "/var/lib/relicscan/token");
}

TEST(DefaultConfig, HoldsEveryKeyTheCheckerKnows)
{
	const toml::table file = toml::parse_file(kDefaultConfig);
	const nlohmann::json known = stationConfigJson(parseStationConfig("", "empty.toml").config);
	size_t keys = 0;
	for (const auto &[section, entries] : known.items()) {
		const toml::table *t = file[section].as_table();
		ASSERT_NE(t, nullptr) << "no [" << section << "] in " << kDefaultConfig;
		for (const auto &[key, value] : entries.items()) {
			EXPECT_TRUE(t->contains(key)) << "[" << section << "] " << key << " missing from " << kDefaultConfig;
			++keys;
		}
		EXPECT_EQ(t->size(), entries.size()) << "[" << section << "]";
	}
	EXPECT_EQ(file.size(), known.size());
	EXPECT_GT(keys, 0u); // 49 in 11 sections today
}

TEST(DefaultConfig, CommentedHardwareStringsAreAccepted)
{
	const std::string text = readFile(kDefaultConfig);
	// "#camera = "libcamera:0"   # ..." under [drivers]: the alternatives to the active line.
	const std::regex commented(R"(^#(turntable|camera|projector|button|led) = ("[^"]*"))");
	std::istringstream lines(text);
	std::string line;
	int alternatives = 0;
	while (std::getline(lines, line)) {
		std::smatch m;
		if (!std::regex_search(line, m, commented))
			continue;
		const std::string key = m[1], value = m[2];
		// The file with that line active instead of the sim one.
		std::string edited = std::regex_replace(text, std::regex("(^|\n)" + key + " = \"[^\"]*\""),
							"$1" + key + " = " + value, std::regex_constants::format_first_only);
		ASSERT_NE(edited, text) << key;
		if (key == "turntable") // a gpiod table needs its STEP and DIR lines
			edited = std::regex_replace(
				std::regex_replace(edited, std::regex("\nstep_line = -1"), "\nstep_line = 17"),
				std::regex("\ndir_line = -1"), "\ndir_line = 27");
		const StationConfigResult r = parseStationConfig(edited, "station.toml");
		EXPECT_TRUE(r.status.ok()) << key << " = " << value << ": " << r.status.message();
		if (key == "button")
			EXPECT_TRUE(r.config.buttonWired && r.config.button.line.offset == 5) << value;
		else if (key == "led")
			EXPECT_TRUE(r.config.ledWired && r.config.led.line.offset == 26) << value;
		else
			EXPECT_FALSE(r.config.onVirtualRig()) << key << " = " << value;
		++alternatives;
	}
	EXPECT_GE(alternatives, 6);
}

TEST(DefaultConfig, AMisspeltKeyIsRefusedNamingIt)
{
	std::string text = readFile(kDefaultConfig);
	const auto at = text.find("\nport = 8080");
	ASSERT_NE(at, std::string::npos);
	text.replace(at, 12, "\nprot = 8080");
	const StationConfigResult r = parseStationConfig(text, "station.toml");
	EXPECT_FALSE(r.status.ok());
	EXPECT_NE(r.status.message().find("prot"), std::string::npos) << r.status.message();
}

/* The station's TOML config and its API token, against what the file says and what the kernel
 * reports about the token file. */
#include <cctype>
#include <fcntl.h>
#include <fstream>
#include <sys/stat.h>
#include <thread>

#include <gtest/gtest.h>

#include "station_config.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::station;
namespace fs = std::filesystem;

namespace {

struct BadCase {
	const char *toml;
	const char *mustName; // what the one line must contain ("[http] port")
	const char *why;      // and a word of the reason
};

const BadCase kBad[] = {
	// unknown sections and keys
	{"[htp]\nport = 1\n", "[htp]", "unknown section"},
	{"views = 3\n", "views", "outside any section"},
	{"[http]\nprot = 8080\n", "[http] prot", "unknown key"},
	{"[storage]\nstatedir = \"/x\"\n", "[storage] statedir", "unknown key"},
	{"[drivers]\ncamra = \"sim\"\n", "[drivers] camra", "unknown key"},
	{"[turntable]\nstep = 3\n", "[turntable] step", "unknown key"},
	{"[camera]\nexposure_time = 3\n", "[camera] exposure_time", "unknown key"},
	{"[projector]\nresolution = \"1x1\"\n", "[projector] resolution", "unknown key"},
	{"[button]\nlong_press = 3\n", "[button] long_press", "unknown key"},
	{"[led]\nactive_high = true\n", "[led] active_high", "unknown key"},
	{"[sim]\nscene_file = \"\"\n", "[sim] scene_file", "unknown key"},
	{"[scan]\nview = 3\n", "[scan] view", "unknown key"},
	{"[unfold]\nrow = 3\n", "[unfold] row", "unknown key"},
	{"[http.extra]\nx = 1\n", "[http] extra", "unknown key"},
	{"[[http]]\nport = 1\n", "[http]", "must be a section"},
	// wrong types
	{"[http]\nport = \"8080\"\n", "[http] port", "integer"},
	{"[http]\nport = 8080.0\n", "[http] port", "integer"},
	{"[http]\nbind = 0\n", "[http] bind", "string"},
	{"[http]\ntoken_file = true\n", "[http] token_file", "string"},
	{"[http]\ntimeout_s = [1]\n", "[http] timeout_s", "integer"},
	{"[storage]\nmin_free_mb = \"500\"\n", "[storage] min_free_mb", "integer"},
	{"[storage]\nstate_dir = 1\n", "[storage] state_dir", "string"},
	{"[drivers]\nturntable = 1\n", "[drivers] turntable", "string"},
	{"[turntable]\nrealtime = 1\n", "[turntable] realtime", "true or false"},
	{"[turntable]\ngear_ratio = \"2\"\n", "[turntable] gear_ratio", "number"},
	{"[turntable]\nmicrosteps = 16.0\n", "[turntable] microsteps", "integer"},
	{"[camera]\npixel_format = 8\n", "[camera] pixel_format", "string"},
	{"[camera]\nfps = \"15\"\n", "[camera] fps", "number"},
	{"[button]\nactive_low = \"yes\"\n", "[button] active_low", "true or false"},
	{"[led]\nactive_low = 0\n", "[led] active_low", "true or false"},
	{"[scan]\nicp = \"no\"\n", "[scan] icp", "true or false"},
	{"[scan]\nvoxel_mm = 1979-05-27\n", "[scan] voxel_mm", "number"},
	{"[unfold]\nrows = 2.5\n", "[unfold] rows", "integer"},
	// out of range
	{"[http]\nport = 70000\n", "[http] port", "70000 is out of range 1..65535"},
	{"[http]\nport = 0\n", "[http] port", "out of range"},
	{"[http]\nmax_connections_per_client = 0\n", "[http] max_connections_per_client", "out of range 1..64"},
	{"[http]\nmax_connections_per_client = 65\n", "[http] max_connections_per_client", "out of range"},
	{"[http]\ntimeout_s = 601\n", "[http] timeout_s", "out of range 1..600"},
	{"[http]\nbind = \"example.org\"\n", "[http] bind", "not an IPv4 or IPv6"},
	{"[http]\ntoken_file = \"\"\n", "[http] token_file", "empty"},
	{"[http]\ntls_cert = \"/etc/hostname\"\n", "[http] tls_key", "both or neither"},
	{"[http]\ntls_key = \"/etc/hostname\"\n", "[http] tls_cert", "both or neither"},
	{"[http]\ntls_cert = \"/nonexistent/c.pem\"\ntls_key = \"/nonexistent/k.pem\"\n", "[http] tls_cert",
	 "no such file"},
	{"[http]\nweb_root = \"/nonexistent/web\"\n", "[http] web_root", "no such folder"},
	{"[storage]\nmin_free_mb = -1\n", "[storage] min_free_mb", "out of range 0..10000000"},
	{"[storage]\nmin_free_mb = 10000001\n", "[storage] min_free_mb", "out of range"},
	{"[storage]\nstate_dir = \"\"\n", "[storage] state_dir", "empty"},
	{"[drivers]\nturntable = \"usb:0\"\n", "[drivers] turntable", "gpiod:CHIP"},
	{"[drivers]\nturntable = \"gpiod\"\n", "[drivers] turntable", "gpiod:CHIP"},
	{"[drivers]\nturntable = \"sim:x\"\n", "[drivers] turntable", "gpiod:CHIP"},
	{"[drivers]\nturntable = \"GPIOD:/dev/gpiochip0\"\n", "[drivers] turntable", "lower-case"},
	{"[drivers]\ncamera = \"v4l2\"\n", "[drivers] camera", "v4l2:/dev/videoN"},
	{"[drivers]\ncamera = \"drm:/dev/dri/card0\"\n", "[drivers] camera", "v4l2:/dev/videoN"},
	{"[drivers]\ncamera = \"\"\n", "[drivers] camera", "empty"},
	{"[drivers]\nprojector = \"v4l2:/dev/video0\"\n", "[drivers] projector", "drm:"},
	{"[drivers]\nbutton = \"gpiod:/dev/gpiochip0\"\n", "[drivers] button", "gpiod:CHIP:LINE"},
	{"[drivers]\nbutton = \"gpiod:/dev/gpiochip0:x\"\n", "[drivers] button", "gpiod:CHIP:LINE"},
	{"[drivers]\nbutton = \"gpiod:/dev/gpiochip0:5000\"\n", "[drivers] button", "out of range 0..4095"},
	{"[drivers]\nbutton = \"gpiod::17\"\n", "[drivers] button", "gpiod:CHIP:LINE"},
	{"[drivers]\nled = \"v4l2:/dev/video0\"\n", "[drivers] led", "gpiod:CHIP:LINE"},
	{"[drivers]\nbutton = \"gpiod:gpiochip0:4\"\nled = \"gpiod:gpiochip0:4\"\n", "[drivers] led",
	 "button's line"},
	{"[turntable]\nstep_line = -2\n", "[turntable] step_line", "out of range -1..4095"},
	{"[turntable]\nmicrosteps = 0\n", "[turntable] microsteps", "out of range 1..256"},
	{"[turntable]\nmicrosteps = 512\n", "[turntable] microsteps", "out of range"},
	{"[turntable]\nmicrosteps = 12\n", "[turntable] microsteps", "power of two"},
	{"[turntable]\nfull_steps_per_rev = 0\n", "[turntable] full_steps_per_rev", "out of range"},
	{"[turntable]\ngear_ratio = 0\n", "[turntable] gear_ratio", "out of range (0, 1000]"},
	{"[turntable]\ngear_ratio = 1.0001\n", "[turntable] gear_ratio", "whole number"},
	{"[turntable]\nmax_speed_deg_s = -5\n", "[turntable] max_speed_deg_s", "out of range"},
	{"[turntable]\nmax_speed_deg_s = nan\n", "[turntable] max_speed_deg_s", "out of range"},
	{"[turntable]\naccel_deg_s2 = inf\n", "[turntable] accel_deg_s2", "out of range"},
	{"[turntable]\nhome_speed_deg_s = 0\n", "[turntable] home_speed_deg_s", "out of range"},
	{"[turntable]\nhome_speed_deg_s = 90\n", "[turntable] home_speed_deg_s", "above max_speed_deg_s"},
	{"[turntable]\nhome_offset_deg = 400\n", "[turntable] home_offset_deg", "out of range -360..360"},
	{"[drivers]\nturntable = \"gpiod:/dev/gpiochip0\"\n", "[turntable] step_line", "must be set"},
	{"[drivers]\nturntable = \"gpiod:/dev/gpiochip0\"\n[turntable]\nstep_line = 17\n", "[turntable] dir_line",
	 "must be set"},
	{"[drivers]\nturntable = \"gpiod:/dev/gpiochip0\"\n[turntable]\nstep_line = 17\ndir_line = 17\n",
	 "[turntable] dir_line", "also step_line"},
	{"[drivers]\nturntable = \"gpiod:/dev/gpiochip0\"\nbutton = \"gpiod:gpiochip0:27\"\n"
	 "[turntable]\nstep_line = 17\ndir_line = 27\n",
	 "[turntable] dir_line", "button's line"},
	{"[camera]\nwidth = 8\n", "[camera] width", "out of range 16..16384"},
	{"[camera]\nheight = 20000\n", "[camera] height", "out of range"},
	{"[camera]\npixel_format = \"yuyv\"\n", "[camera] pixel_format", "not one of rgb8, grey8"},
	{"[camera]\nfps = 0\n", "[camera] fps", "out of range (0, 1000]"},
	{"[camera]\nexposure_us = -1\n", "[camera] exposure_us", "out of range"},
	{"[camera]\nexposure = \"manual\"\n", "[camera] exposure", "\"auto\" or microseconds"},
	{"[camera]\nexposure = 0\n", "[camera] exposure", "out of range"},
	{"[camera]\nexposure = 8000\nexposure_us = 8000\n", "[camera] exposure", "give one"},
	{"[scan]\nhdr = 4\n", "[scan] hdr", "\"auto\", \"off\", 2 or 3"},
	{"[scan]\nhdr = \"on\"\n", "[scan] hdr", "\"auto\", \"off\", 2 or 3"},
	{"[camera]\ngain = 1001\n", "[camera] gain", "out of range"},
	{"[projector]\nmode = \"1920*1080\"\n", "[projector] mode", "WIDTHxHEIGHT"},
	{"[projector]\nconnector = \"HDMI A 1\"\n", "[projector] connector", "not a connector name"},
	{"[button]\nbias = \"up\"\n", "[button] bias", "not one of"},
	{"[button]\nlong_press_ms = 50\n", "[button] long_press_ms", "out of range 100..60000"},
	{"[button]\ndebounce_ms = -1\n", "[button] debounce_ms", "out of range 0..1000"},
	{"[button]\nlong_press_ms = 200\ndebounce_ms = 300\n", "[button] debounce_ms", "not below long_press_ms"},
	{"[sim]\nscene = \"/nonexistent/scene.toml\"\n", "[sim] scene", "no such file"},
	{"[sim]\nscene = \"/etc\"\n", "[sim] scene", "not a regular file"},
	{"[scan]\nviews = 0\n", "[scan] views", "0 is out of range 1..360"},
	{"[scan]\nviews = 361\n", "[scan] views", "out of range"},
	{"[scan]\nvoxel_mm = 10.5\n", "[scan] voxel_mm", "out of range 0..10"},
	{"[unfold]\nrows = 0\n", "[unfold] rows", "out of range 1..1000"},
	{"[unfold]\nrows = 1001\n", "[unfold] rows", "out of range"},
	{"[unfold]\ncols = 2\n", "[unfold] cols", "out of range 3..3600"},
	{"[unfold]\ncols = 3601\n", "[unfold] cols", "out of range"},
	{"[calibration]\nboard_cols = 2\n", "[calibration] board_cols", "out of range 3..50"},
	{"[calibration]\nboard_rows = 51\n", "[calibration] board_rows", "out of range 3..50"},
	{"[calibration]\nsquare_mm = 0.5\n", "[calibration] square_mm", "out of range 1..200"},
	{"[calibration]\nsquare_mm = \"10\"\n", "[calibration] square_mm", "number"},
	{"[calibration]\nsquare = 10\n", "[calibration] square", "unknown key"},
	{"[calibration]\nlift_mm = -1\n", "[calibration] lift_mm", "out of range 0..200"},
	// not TOML at all
	{"[http\nport = 1\n", "station.toml:1:", ""},
	{"[http]\nport = 1\nport = 2\n", "station.toml:3:", ""},
};

void writeFile(const fs::path &p, const std::string &text, mode_t mode)
{
	{
		std::ofstream f(p, std::ios::binary | std::ios::trunc);
		f << text;
	}
	ASSERT_EQ(::chmod(p.c_str(), mode), 0);
}

mode_t modeOf(const fs::path &p)
{
	struct stat st;
	EXPECT_EQ(::stat(p.c_str(), &st), 0);
	return st.st_mode & 07777;
}

} // namespace

TEST(StationConfig, EveryBadKeyTypeAndRangeIsRefusedNamingIt)
{
	for (const BadCase &c : kBad) {
		SCOPED_TRACE(c.toml);
		const StationConfigResult r = parseStationConfig(c.toml, "station.toml");
		ASSERT_FALSE(r.status.ok());
		EXPECT_EQ(r.status.code(), StatusCode::InvalidArgument);
		const std::string &m = r.status.message();
		EXPECT_EQ(m.rfind("station.toml:", 0), 0u) << m;          // names the file first
		EXPECT_NE(m.find(c.mustName), std::string::npos) << m;    // ... the section and key
		EXPECT_NE(m.find(c.why), std::string::npos) << m;         // ... and why
		EXPECT_EQ(m.find('\n'), std::string::npos) << m;          // one line
	}
}

TEST(StationConfig, DefaultsAreTheDocumentedOnes)
{
	const StationConfigResult r = parseStationConfig("", "empty.toml");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const StationConfig &c = r.config;
	EXPECT_EQ(c.http.bind, "0.0.0.0");
	EXPECT_EQ(c.http.port, 8080);
	EXPECT_EQ(c.http.tokenFile, "/var/lib/relicscan/token");
	EXPECT_TRUE(c.http.tlsCert.empty());
	EXPECT_TRUE(c.http.tlsKey.empty());
	EXPECT_EQ(c.http.maxConnectionsPerClient, 8);
	EXPECT_EQ(c.http.timeoutS, 10);
	EXPECT_EQ(c.storage.stateDir, "/var/lib/relicscan");
	EXPECT_EQ(c.storage.minFreeMb, 500);
	EXPECT_EQ(c.drivers.turntable, "sim");
	EXPECT_EQ(c.drivers.camera, "sim");
	EXPECT_EQ(c.drivers.projector, "sim");
	EXPECT_EQ(c.turntable.device, "sim");
	EXPECT_EQ(c.camera.device, "sim");
	EXPECT_EQ(c.projector.device, "sim");
	EXPECT_TRUE(c.onVirtualRig());
	EXPECT_FALSE(c.buttonWired);
	EXPECT_FALSE(c.ledWired);
	EXPECT_FALSE(c.turntable.realtime);
	EXPECT_FALSE(c.turntable.lockMemory);
	EXPECT_EQ(c.button.longPressMs, 2000.0);
	EXPECT_EQ(c.scan.views, 24);
	EXPECT_EQ(c.scan.voxelMm, 0.25);
	EXPECT_FALSE(c.scan.icp);
	EXPECT_EQ(c.unfold.rows, 20);
	EXPECT_EQ(c.unfold.cols, 36);
	EXPECT_EQ(c.calibration.boardCols, 8); // the virtual rig's board
	EXPECT_EQ(c.calibration.boardRows, 6);
	EXPECT_EQ(c.calibration.squareMm, 12.0);
	EXPECT_EQ(c.calibration.liftMm, 15.0);
	EXPECT_EQ(c.turntable.stepper.validate(), "");
	EXPECT_FALSE(c.camera.controls.exposureUs.has_value());
	EXPECT_FALSE(c.camera.controls.analogueGain.has_value());
}

TEST(StationConfig, HardwareFileFillsTheDriverConfigs)
{
	const char *text = R"(
[http]
bind = "::"
port = 8443
timeout_s = 30
[storage]
state_dir = "/srv/relicscan"
min_free_mb = 2000
[drivers]
turntable = "gpiod:/dev/gpiochip0"
camera = "v4l2:/dev/video0"
projector = "drm:/dev/dri/card1"
button = "gpiod:/dev/gpiochip0:17"
led = "gpiod:gpiochip1:5"
[turntable]
step_line = 22
dir_line = 23
enable_line = 24
home_line = 25
dir_active_low = true
home_active_low = true
microsteps = 8
full_steps_per_rev = 200
gear_ratio = 4.5
max_speed_deg_s = 30
accel_deg_s2 = 60.5
home_speed_deg_s = 10
home_offset_deg = -12.5
realtime = true
[camera]
width = 1920
height = 1080
pixel_format = "rgb8"
fps = 30
exposure_us = 8000
gain = 2
[projector]
connector = "HDMI-A-1"
mode = "1280x720@60"
[button]
active_low = true
bias = "pull-up"
long_press_ms = 2500
debounce_ms = 30
[led]
active_low = true
[scan]
views = 12
voxel_mm = 0
icp = true
[unfold]
rows = 40
cols = 120
[calibration]
board_cols = 11
board_rows = 8
square_mm = 15.5
lift_mm = 0
)";
	const StationConfigResult r = parseStationConfig(text, "hw.toml");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const StationConfig &c = r.config;
	EXPECT_FALSE(c.onVirtualRig());
	EXPECT_EQ(c.http.bind, "::");
	EXPECT_EQ(c.http.port, 8443);
	EXPECT_EQ(c.storage.minFreeMb, 2000);
	// "gpiod:/dev/gpiochip0:17": the chip for the driver, the line apart
	EXPECT_TRUE(c.buttonWired);
	EXPECT_EQ(c.drivers.button, "gpiod:/dev/gpiochip0:17");
	EXPECT_EQ(c.button.device, "gpiod:/dev/gpiochip0");
	EXPECT_EQ(c.button.line.offset, 17);
	EXPECT_TRUE(c.button.line.activeLow);
	EXPECT_EQ(c.button.line.bias, drivers::GpioBias::PullUp);
	EXPECT_EQ(c.button.longPressMs, 2500.0);
	EXPECT_EQ(c.button.debounceMs, 30.0);
	EXPECT_TRUE(c.ledWired);
	EXPECT_EQ(c.led.device, "gpiod:gpiochip1");
	EXPECT_EQ(c.led.line.offset, 5);
	EXPECT_TRUE(c.led.line.activeLow);
	EXPECT_EQ(c.turntable.device, "gpiod:/dev/gpiochip0");
	EXPECT_EQ(c.turntable.step.offset, 22);
	EXPECT_EQ(c.turntable.dir.offset, 23);
	EXPECT_EQ(c.turntable.enable.offset, 24);
	EXPECT_EQ(c.turntable.home.offset, 25);
	EXPECT_TRUE(c.turntable.dir.activeLow);
	EXPECT_FALSE(c.turntable.enable.activeLow);
	EXPECT_TRUE(c.turntable.home.activeLow);
	EXPECT_EQ(c.turntable.stepper.microsteps, 8);
	EXPECT_EQ(c.turntable.stepper.gearRatio, 4.5);
	EXPECT_EQ(c.turntable.stepper.microstepsPerRevolution(), 200 * 8 * 9 / 2);
	EXPECT_EQ(c.turntable.stepper.maxSpeedDegS, 30.0);
	EXPECT_EQ(c.turntable.stepper.accelDegS2, 60.5);
	EXPECT_EQ(c.turntable.stepper.homeSpeedDegS, 10.0);
	EXPECT_EQ(c.turntable.stepper.homeOffsetDeg, -12.5);
	EXPECT_TRUE(c.turntable.realtime);
	EXPECT_TRUE(c.turntable.lockMemory); // with realtime
	EXPECT_EQ(c.turntable.stepper.validate(), "");
	EXPECT_EQ(c.camera.device, "v4l2:/dev/video0");
	EXPECT_EQ(c.camera.format.width, 1920u);
	EXPECT_EQ(c.camera.format.height, 1080u);
	EXPECT_EQ(c.camera.format.format, drivers::PixelFormat::Rgb8);
	EXPECT_EQ(c.camera.format.fps, 30.0);
	EXPECT_EQ(c.camera.controls.exposureUs.value_or(-1), 8000.0);
	EXPECT_EQ(c.camera.controls.analogueGain.value_or(-1), 2.0);
	EXPECT_EQ(c.projector.device, "drm:/dev/dri/card1");
	EXPECT_EQ(c.projector.connector, "HDMI-A-1");
	EXPECT_EQ(c.projector.mode, "1280x720@60");
	EXPECT_EQ(c.scan.views, 12);
	EXPECT_EQ(c.scan.voxelMm, 0.0);
	EXPECT_TRUE(c.scan.icp);
	EXPECT_EQ(c.unfold.rows, 40);
	EXPECT_EQ(c.unfold.cols, 120);
	EXPECT_EQ(c.calibration.boardCols, 11);
	EXPECT_EQ(c.calibration.boardRows, 8);
	EXPECT_EQ(c.calibration.squareMm, 15.5);
	EXPECT_EQ(c.calibration.liftMm, 0.0);

	// The JSON snapshot uses the file's names and values.
	const nlohmann::json j = stationConfigJson(c);
	EXPECT_EQ(j["http"]["port"], 8443);
	EXPECT_EQ(j["drivers"]["button"], "gpiod:/dev/gpiochip0:17");
	EXPECT_EQ(j["turntable"]["gear_ratio"], 4.5);
	EXPECT_EQ(j["camera"]["pixel_format"], "rgb8");
	EXPECT_EQ(j["button"]["bias"], "pull-up");
	EXPECT_EQ(j["unfold"]["cols"], 120);
	EXPECT_EQ(j["calibration"]["square_mm"], 15.5);
	EXPECT_EQ(j["storage"]["state_dir"], "/srv/relicscan");
}

TEST(StationConfig, MockAndSimLinesAndNone)
{
	const StationConfigResult r = parseStationConfig(
		"[drivers]\nturntable = \"mock:stall\"\ncamera = \"mock\"\nbutton = \"mock\"\nled = \"sim\"\n", "m.toml");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.config.turntable.device, "mock:stall");
	EXPECT_TRUE(r.config.buttonWired);
	EXPECT_EQ(r.config.button.device, "mock");
	EXPECT_EQ(r.config.button.line.offset, -1);
	EXPECT_TRUE(r.config.ledWired);
	EXPECT_EQ(r.config.led.device, "sim");
	EXPECT_FALSE(r.config.onVirtualRig());
}

TEST(StationConfig, FileLoadNamesTheFileAndItsAbsence)
{
	test::TempDir dir;
	const fs::path file = dir.path() / "station.toml";
	writeFile(file, "[scan]\nviews = 400\n", 0644);
	StationConfigResult r = loadStationConfig(file);
	ASSERT_EQ(r.status.code(), StatusCode::InvalidArgument);
	EXPECT_EQ(r.status.message(), file.string() + ": [scan] views: 400 is out of range 1..360");

	writeFile(file, "[scan]\nviews = 8\n", 0644);
	r = loadStationConfig(file);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.config.scan.views, 8);
	EXPECT_EQ(r.config.source, file);

	r = loadStationConfig(dir.path() / "absent.toml");
	EXPECT_EQ(r.status.code(), StatusCode::NotFound);
	EXPECT_NE(r.status.message().find("absent.toml"), std::string::npos);
}

TEST(StationToken, MadeOnceAs0600HexAndReadBack)
{
	test::TempDir dir;
	const fs::path file = dir.path() / "state" / "sub" / "token";
	const TokenResult first = loadOrCreateToken(file);
	ASSERT_TRUE(first.status.ok()) << first.status.message();
	EXPECT_TRUE(first.created);
	ASSERT_EQ(first.token.size(), 64u);
	for (char c : first.token)
		EXPECT_TRUE(std::isxdigit(static_cast<unsigned char>(c)) && !std::isupper(static_cast<unsigned char>(c))) << c;
	EXPECT_EQ(modeOf(file), 0600u);
	EXPECT_EQ(modeOf(file.parent_path()), 0700u);
	EXPECT_EQ(modeOf(file.parent_path().parent_path()), 0700u);
	// Nothing else left beside it (the temporary name is gone).
	EXPECT_EQ(std::distance(fs::directory_iterator(file.parent_path()), fs::directory_iterator()), 1);

	const TokenResult second = loadOrCreateToken(file);
	ASSERT_TRUE(second.status.ok()) << second.status.message();
	EXPECT_FALSE(second.created);
	EXPECT_EQ(second.token, first.token);
	const TokenResult read = readToken(file);
	ASSERT_TRUE(read.status.ok());
	EXPECT_EQ(read.token, first.token);

	// Two stations never share a token (32 random bytes each).
	const TokenResult other = loadOrCreateToken(dir.path() / "token2");
	ASSERT_TRUE(other.status.ok());
	EXPECT_NE(other.token, first.token);
}

TEST(StationToken, OpenFilesShortOrEmptyOnesAreRefused)
{
	test::TempDir dir;
	const fs::path file = dir.path() / "token";
	const std::string good(40, 'a');
	writeFile(file, good + "\n", 0644);
	TokenResult r = loadOrCreateToken(file);
	EXPECT_FALSE(r.status.ok());
	EXPECT_TRUE(r.token.empty());
	EXPECT_NE(r.status.message().find("0644"), std::string::npos) << r.status.message();
	EXPECT_NE(r.status.message().find("group or others"), std::string::npos) << r.status.message();
	EXPECT_EQ(modeOf(file), 0644u); // not silently "fixed" nor replaced
	r = readToken(file);
	EXPECT_FALSE(r.status.ok());
	writeFile(file, good + "\n", 0640);
	EXPECT_FALSE(readToken(file).status.ok());
	writeFile(file, good + "\n", 0602);
	EXPECT_FALSE(readToken(file).status.ok());

	writeFile(file, good + "\n", 0600);
	r = readToken(file);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.token, good);

	writeFile(file, "", 0600);
	r = loadOrCreateToken(file);
	EXPECT_FALSE(r.status.ok());
	EXPECT_NE(r.status.message().find("empty"), std::string::npos) << r.status.message();
	writeFile(file, std::string(31, 'b'), 0600);
	r = loadOrCreateToken(file);
	EXPECT_FALSE(r.status.ok());
	EXPECT_NE(r.status.message().find("32"), std::string::npos) << r.status.message();
	writeFile(file, std::string(20, 'b') + " " + std::string(20, 'b'), 0600);
	EXPECT_FALSE(readToken(file).status.ok());

	EXPECT_EQ(readToken(dir.path() / "absent").status.code(), StatusCode::NotFound);
}

TEST(StationToken, TokensEqualComparesEveryByte)
{
	const std::string a(64, 'a');
	EXPECT_TRUE(tokensEqual(a, a));
	EXPECT_TRUE(tokensEqual(a, std::string(64, 'a')));
	for (size_t i : {size_t(0), size_t(31), size_t(63)}) {
		std::string b = a;
		b[i] = 'b';
		EXPECT_FALSE(tokensEqual(a, b)) << i;
	}
	EXPECT_FALSE(tokensEqual(a, a.substr(0, 63)));
	EXPECT_FALSE(tokensEqual(a, a + "a"));
	EXPECT_FALSE(tokensEqual(a, ""));
	EXPECT_FALSE(tokensEqual(std::string("a\0b", 3), std::string("a\0c", 3)));
}

TEST(StationToken, TwoStartsAtOnceAgreeOnOneToken)
{
	for (int round = 0; round < 20; ++round) {
		test::TempDir dir;
		const fs::path file = dir.path() / "token";
		TokenResult a, b;
		std::thread ta([&] { a = loadOrCreateToken(file); });
		std::thread tb([&] { b = loadOrCreateToken(file); });
		ta.join();
		tb.join();
		ASSERT_TRUE(a.status.ok()) << a.status.message();
		ASSERT_TRUE(b.status.ok()) << b.status.message();
		EXPECT_EQ(a.token, b.token);
		EXPECT_EQ(readToken(file).token, a.token);
		EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
	}
}

/* [turntable] settle_ms, step_late_limit_us, step_pulse_us: the values reach TurntableConfig in
 * its units, the defaults are the driver's, and a bad one is refused with one line. */
TEST(StationConfig, TurntableTimingKeys)
{
	const StationConfigResult d = parseStationConfig("", "empty.toml");
	ASSERT_TRUE(d.status.ok()) << d.status.message();
	EXPECT_EQ(d.config.turntable.settleNs, 0);
	EXPECT_EQ(d.config.turntable.stepLateLimitNs, 20'000'000);
	EXPECT_EQ(d.config.turntable.stepPulseNs, 2'000);

	const StationConfigResult r = parseStationConfig(
		"[turntable]\nsettle_ms = 250.5\nstep_late_limit_us = 5000\nstep_pulse_us = 0.5\n", "station.toml");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.config.turntable.settleNs, 250'500'000);
	EXPECT_EQ(r.config.turntable.stepLateLimitNs, 5'000'000);
	EXPECT_EQ(r.config.turntable.stepPulseNs, 500);
	const auto j = stationConfigJson(r.config);
	EXPECT_DOUBLE_EQ(j["turntable"]["settle_ms"].get<double>(), 250.5);
	EXPECT_EQ(j["turntable"]["step_late_limit_us"].get<int64_t>(), 5000);
	EXPECT_DOUBLE_EQ(j["turntable"]["step_pulse_us"].get<double>(), 0.5);
	const StationConfigResult off = parseStationConfig("[turntable]\nstep_late_limit_us = 0\n", "station.toml");
	ASSERT_TRUE(off.status.ok()) << off.status.message();
	EXPECT_EQ(off.config.turntable.stepLateLimitNs, 0); // no limit

	const BadCase bad[] = {
		{"[turntable]\nsettle_ms = -1\n", "[turntable] settle_ms", "out of range 0..10000"},
		{"[turntable]\nsettle_ms = 20000\n", "[turntable] settle_ms", "out of range"},
		{"[turntable]\nsettle_ms = \"1\"\n", "[turntable] settle_ms", "number"},
		{"[turntable]\nstep_late_limit_us = 2000000\n", "[turntable] step_late_limit_us", "out of range 0..1000000"},
		{"[turntable]\nstep_late_limit_us = 1.5\n", "[turntable] step_late_limit_us", "integer"},
		{"[turntable]\nstep_pulse_us = 0.05\n", "[turntable] step_pulse_us", "out of range 0.1..1000"},
		{"[turntable]\nstep_pulse_us = 5000\n", "[turntable] step_pulse_us", "out of range"},
		{"[turntable]\nsettle = 10\n", "[turntable] settle", "unknown key"},
	};
	for (const BadCase &c : bad) {
		SCOPED_TRACE(c.toml);
		const StationConfigResult e = parseStationConfig(c.toml, "station.toml");
		ASSERT_FALSE(e.status.ok());
		const std::string &m = e.status.message();
		EXPECT_NE(m.find(c.mustName), std::string::npos) << m;
		EXPECT_NE(m.find(c.why), std::string::npos) << m;
		EXPECT_EQ(m.find('\n'), std::string::npos) << m;
	}
}

/* [camera] white_balance_k: 0 leaves white balance automatic, 1000..20000 fixes it. */
TEST(StationConfig, CameraWhiteBalanceKey)
{
	const StationConfigResult d = parseStationConfig("", "empty.toml");
	ASSERT_TRUE(d.status.ok()) << d.status.message();
	EXPECT_FALSE(d.config.camera.controls.whiteBalanceK.has_value());
	const StationConfigResult r = parseStationConfig("[camera]\nwhite_balance_k = 4600\n", "station.toml");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.config.camera.controls.whiteBalanceK.value_or(0), 4600.0);
	EXPECT_EQ(stationConfigJson(r.config)["camera"]["white_balance_k"].get<double>(), 4600.0);
	for (const char *bad : {"[camera]\nwhite_balance_k = 500\n", "[camera]\nwhite_balance_k = 30000\n",
				"[camera]\nwhite_balance_k = \"warm\"\n"}) {
		SCOPED_TRACE(bad);
		const StationConfigResult e = parseStationConfig(bad, "station.toml");
		ASSERT_FALSE(e.status.ok());
		EXPECT_NE(e.status.message().find("[camera] white_balance_k"), std::string::npos) << e.status.message();
		EXPECT_EQ(e.status.message().find('\n'), std::string::npos);
	}
}

TEST(StationConfig, ExposurePerRelicAndHdrKeys)
{
	/* The default: metered per relic, HDR where the levels need it. */
	const StationConfigResult d = parseStationConfig("", "empty.toml");
	ASSERT_TRUE(d.status.ok());
	EXPECT_TRUE(d.config.scan.meterExposure);
	EXPECT_EQ(d.config.scan.hdr, sl::HdrMode::Auto);
	EXPECT_FALSE(d.config.camera.controls.exposureUs);
	const StationConfigResult a = parseStationConfig("[camera]\nexposure = \"auto\"\n[scan]\nhdr = 3\n", "a.toml");
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	EXPECT_TRUE(a.config.scan.meterExposure);
	EXPECT_EQ(a.config.scan.hdr, sl::HdrMode::Three);
	/* A number: that exposure, fixed, not metered (as exposure_us, the older spelling). */
	for (const char *text : {"[camera]\nexposure = 8000\n[scan]\nhdr = \"off\"\n", "[camera]\nexposure_us = 8000\n[scan]\nhdr = \"off\"\n"}) {
		const StationConfigResult f = parseStationConfig(text, "f.toml");
		ASSERT_TRUE(f.status.ok()) << f.status.message();
		EXPECT_FALSE(f.config.scan.meterExposure) << text;
		EXPECT_EQ(f.config.camera.controls.exposureUs.value_or(0), 8000) << text;
		EXPECT_EQ(f.config.scan.hdr, sl::HdrMode::Off);
		EXPECT_EQ(stationConfigJson(f.config)["camera"]["exposure"], 8000);
	}
	EXPECT_EQ(stationConfigJson(a.config)["camera"]["exposure"], "auto");
	EXPECT_EQ(stationConfigJson(a.config)["scan"]["hdr"], 3);
	EXPECT_EQ(parseStationConfig("[scan]\nhdr = 2\n", "b.toml").config.scan.hdr, sl::HdrMode::Two);
}

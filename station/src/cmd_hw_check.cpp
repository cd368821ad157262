/*
 * relicscan hw-check: what a field engineer runs first on a new station. Lists the GPIO chips
 * and lines, video nodes with formats and controls, libcamera cameras and DRM connectors; with
 * --exercise blinks the LED, turns the table a quarter turn and back, shows a test pattern and
 * grabs frames of it. Says what is missing line by line, exits non-zero then; never throws.
 */
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "relicscan/common/status.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/factory.h"
#include "relicscan/drivers/gpiod/gpio_turntable.h"
#include "relicscan/drivers/inventory.h"
#include "relicscan/drivers/settle_measure.h"
#include "relicscan/drivers/v4l2/v4l2_io.h"
#include "relicscan/station/commands.h"
#include "station_config.h"

namespace relicscan::station {

namespace {

using namespace relicscan::drivers;

struct HwCheckOptions {
	bool exercise = false;
	std::string gpioChip = "/dev/gpiochip0";
	int step = -1;
	int dir = -1;
	int enable = -1;
	bool enableActiveLow = false;
	int home = -1;
	bool homeActiveLow = false;
	int button = -1;
	int led = -1;
	int fullSteps = 200;
	int microsteps = 16;
	double gear = 1.0;
	bool noRealtime = false;
	std::string camera;    // "" = the first one found
	std::string projector; // "" = the first card with a connected display
	std::string config;    // the daemon's TOML: the turntable as a scan drives it
};

struct Tally {
	int missing = 0;
	int failed = 0;

	void say(const std::string &section, const std::string &line) { std::printf("%s: %s\n", section.c_str(), line.c_str()); }
	void missingLine(const std::string &section, const std::string &why)
	{
		++missing;
		say(section, "missing: " + why);
	}
	void failLine(const std::string &section, const std::string &why)
	{
		++failed;
		say(section, "FAILED: " + why);
	}
};

std::string reason(int error, const std::string &message)
{
	return message.empty() ? errorName(error) : message; // the drivers' messages carry the errno
}

double meanOf(const Frame &f)
{
	if (f.data.empty())
		return 0.0;
	double s = 0;
	for (uint8_t v : f.data)
		s += v;
	return s / double(f.data.size());
}

void exerciseLed(const HwCheckOptions &o, const StationConfig *station, Tally &t)
{
	StatusLedConfig c;
	if (station) {
		if (!station->ledWired) {
			t.say("led", "skipped (" + station->source.string() + " has led = \"" + station->drivers.led + "\")");
			return;
		}
		c = station->led;
		t.say("led", "the station's led: " + station->drivers.led);
	} else if (o.led < 0) {
		t.say("led", "skipped (no --led line)");
		return;
	} else {
		c.device = "gpiod:" + o.gpioChip;
		c.line = {o.led};
	}
	auto led = createStatusLed(c);
	if (!led)
		return t.failLine("led", reason(led.error(), led.message()));
	if (int r = (*led)->set(LedPattern::FastBlink); r < 0)
		return t.failLine("led", reason(r, (*led)->lastError()));
	std::this_thread::sleep_for(std::chrono::seconds(2));
	if (int r = (*led)->set(LedPattern::Off); r < 0)
		return t.failLine("led", reason(r, (*led)->lastError()));
	t.say("led", "blinked fast for 2 s on line " + std::to_string(c.line.offset) + " (did it?)");
}

/* The turntable as the daemon makes it from its config: lines, speeds, the real-time setting. */
TurntableConfig stationTurntable(const StationConfig &station, Tally &t)
{
	const TurntableConfig &c = station.turntable;
	char b[320];
	std::snprintf(b, sizeof(b),
		      "the station's settings (%s): %s, max %.1f deg/s, accel %.1f deg/s^2, %s, memory %s, "
		      "step pulse %.1f us, late limit %.1f ms, settle %.0f ms",
		      station.source.string().c_str(), c.device.c_str(), c.stepper.maxSpeedDegS, c.stepper.accelDegS2,
		      c.realtime ? "realtime" : "not realtime", c.lockMemory ? "locked" : "not locked", c.stepPulseNs / 1e3,
		      double(c.stepLateLimitNs) / 1e6, double(c.settleNs) / 1e6);
	t.say("turntable", b);
	return c;
}

/* The plate's real settle time, by frame differences after a move, with the station's camera
 * (a fixed exposure helps; the calibration board on the plate gives the texture). Needs a camera
 * that is not the virtual rig's; the table is moved 15 degrees and back. */
void measurePlateSettle(const StationConfig &station, Turntable &table, Tally &t)
{
	const CameraConfig &cc = station.camera;
	if (cc.device.empty() || cc.device == "sim" || cc.device.rfind("mock", 0) == 0) {
		t.say("turntable", "settle time not measured (no real camera in " + station.source.string() + ")");
		return;
	}
	auto c = createCamera(cc);
	if (!c)
		return t.failLine("turntable", "settle time: camera: " + reason(c.error(), c.message()));
	Camera &camera = **c;
	if (int r = camera.open(cc.format); r < 0)
		return t.failLine("turntable", "settle time: camera: " + reason(r, camera.lastError()));
	if (int r = camera.start(); r < 0) {
		camera.close();
		return t.failLine("turntable", "settle time: camera: " + reason(r, camera.lastError()));
	}
	const SettleResult s = measureSettleTime(table, camera);
	camera.close();
	const int64_t back = table.rotateBy(-SettleOptions{}.moveRad);
	if (s.status < 0)
		return t.failLine("turntable", "settle time: " + reason(s.status, s.message));
	char b[320];
	std::snprintf(b, sizeof(b),
		      "the plate settled %.0f ms after a 15 degree move (frame differences: peak %.1f, floor %.2f, "
		      "threshold %.2f grey levels, %zu frames); settle_ms is %.0f%s",
		      s.settleNs / 1e6, s.peakDiff, s.floorDiff, s.threshold, s.diffs.size() + 1,
		      double(station.turntable.settleNs) / 1e6,
		      station.turntable.settleNs < s.settleNs ? ": raise it" : "");
	t.say("turntable", b);
	if (back < 0)
		t.failLine("turntable", "moving back: " + reason(int(back), table.lastError()));
}

void exerciseTurntable(const HwCheckOptions &o, const StationConfig *station, Tally &t)
{
	if (!station && (o.step < 0 || o.dir < 0)) {
		t.say("turntable", "skipped (no --step and --dir lines, no --config)");
		return;
	}
	if (station && station->drivers.turntable == "sim") {
		t.say("turntable", "skipped (" + station->source.string() + " has the virtual rig's table)");
		return;
	}
	TurntableConfig c = station ? stationTurntable(*station, t) : TurntableConfig{};
	if (!station) {
		c.device = "gpiod:" + o.gpioChip;
		c.step = {o.step};
		c.dir = {o.dir};
		c.enable = {o.enable, o.enableActiveLow};
		c.home = {o.home, o.homeActiveLow, GpioBias::PullUp};
		c.stepper.fullStepsPerRev = o.fullSteps;
		c.stepper.microsteps = o.microsteps;
		c.stepper.gearRatio = o.gear;
		/* The settings of a scan, so that the lateness printed is the station's: a SCHED_FIFO
		 * stepping thread with its memory locked (--no-realtime for a plain one). */
		c.realtime = !o.noRealtime;
		c.lockMemory = !o.noRealtime;
	}
	auto table = createTurntable(c);
	if (!table)
		return t.failLine("turntable", reason(table.error(), table.message()));
	Turntable &tt = **table;
	if (int r = tt.enable(true); r < 0)
		return t.failLine("turntable", reason(r, tt.lastError()));
	if (c.home.offset >= 0) {
		if (int r = tt.home(); r < 0) {
			t.failLine("turntable", "homing: " + reason(r, tt.lastError()));
			(void)tt.enable(false);
			return;
		}
		t.say("turntable", "homed");
	}
	const int64_t start = tt.positionMicrosteps();
	for (double a : {std::numbers::pi / 2, -std::numbers::pi / 2}) {
		if (int r = tt.rotateBy(a); r < 0) {
			t.failLine("turntable", reason(r, tt.lastError()));
			(void)tt.enable(false);
			return;
		}
		if (auto *g = dynamic_cast<GpioTurntable *>(&tt)) {
			const auto s = g->lastMoveStats();
			char b[320];
			std::snprintf(b, sizeof(b),
				      "%s quarter turn: %lld steps, %lld late (> 100 us), worst %.1f us (limit %.1f ms), "
				      "mean %.1f us, p50 <= %.0f us, p99 <= %.0f us, "
				      "%lld re-plans, shortest interval %.1f us, %s, %s",
				      a > 0 ? "forward" : "back", (long long)s.steps, (long long)s.lateSteps,
				      double(s.maxLateNs) / 1000.0, double(c.stepLateLimitNs) / 1e6, s.meanLateNs() / 1000.0,
				      double(s.lateQuantileNs(0.5)) / 1000.0, double(s.lateQuantileNs(0.99)) / 1000.0,
				      (long long)s.replans,
				      double(s.minIntervalNs) / 1000.0,
				      g->lastMoveRealtime() ? "SCHED_FIFO"
							    : (!c.realtime ? "not real-time (as configured)" : "SCHED_FIFO refused"),
				      g->lockedBytes() ? (std::to_string(g->lockedBytes() / 1024) + " KiB locked").c_str()
						       : "memory not locked");
			t.say("turntable", b);
		}
	}
	if (station)
		measurePlateSettle(*station, tt, t);
	(void)tt.enable(false);
	if (tt.positionMicrosteps() != start)
		return t.failLine("turntable", "position off by " + std::to_string(tt.positionMicrosteps() - start));
	t.say("turntable", "a quarter turn and back: " + std::to_string(tt.microstepsPerRevolution() / 4) +
				   " microsteps each way (did the plate come back to its mark?)");
}

void exerciseButton(const HwCheckOptions &o, const StationConfig *station, Tally &t)
{
	ButtonConfig c;
	if (station) {
		if (!station->buttonWired) {
			t.say("button", "skipped (" + station->source.string() + " has button = \"" + station->drivers.button + "\")");
			return;
		}
		c = station->button;
		t.say("button", "the station's button: " + station->drivers.button);
	} else if (o.button < 0) {
		t.say("button", "skipped (no --button line)");
		return;
	} else {
		c.device = "gpiod:" + o.gpioChip;
		c.line = {o.button, true, GpioBias::PullUp};
	}
	auto button = createButton(c);
	if (!button)
		return t.failLine("button", reason(button.error(), button.message()));
	std::printf("button: press the button within 10 s ...\n");
	std::fflush(stdout);
	ButtonEvent e;
	int r = (*button)->waitEvent(10 * kNsPerS, e);
	if (r == -ETIMEDOUT)
		return t.failLine("button", "no press within 10 s (wiring? active level? pull-up?)");
	if (r < 0)
		return t.failLine("button", reason(r, (*button)->lastError()));
	t.say("button", e.type == ButtonEventType::LongPress ? "long press" : "press");
}

/* Vertical bars: a pattern in which a camera sees columns. */
std::vector<uint8_t> testPattern(uint32_t w, uint32_t h, uint8_t level)
{
	std::vector<uint8_t> p(size_t(w) * h);
	for (uint32_t y = 0; y < h; ++y)
		for (uint32_t x = 0; x < w; ++x)
			p[size_t(y) * w + x] = ((x / 32) % 2) ? level : uint8_t(level / 4);
	return p;
}

/* The projector and camera as configured (an empty device: none to use). */
void exerciseDisplayAndCamera(const CameraConfig &cc, const ProjectorConfig &pc, Tally &t)
{
	std::unique_ptr<Projector> projector;
	if (pc.device.empty()) {
		t.say("projector", "skipped (no display to use)");
	} else {
		auto p = createProjector(pc);
		if (!p) {
			t.failLine("projector", reason(p.error(), p.message()));
		} else if (int r = (*p)->open(); r < 0) {
			t.failLine("projector", reason(r, (*p)->lastError()));
		} else {
			projector = std::move(p.value());
			t.say("projector", "opened " + projector->description());
		}
	}
	std::unique_ptr<Camera> camera;
	if (cc.device.empty()) {
		t.say("camera", "skipped (no camera to use)");
	} else {
		auto c = createCamera(cc);
		if (!c) {
			t.failLine("camera", reason(c.error(), c.message()));
		} else if (int r = (*c)->open(cc.format); r < 0) {
			t.failLine("camera", reason(r, (*c)->lastError()));
		} else if (int s = (*c)->start(); s < 0) {
			t.failLine("camera", reason(s, (*c)->lastError()));
		} else {
			camera = std::move(c.value());
			const auto &f = camera->format();
			char b[128];
			std::snprintf(b, sizeof(b), "streaming %ux%u %s at %.2f fps", f.width, f.height,
				      pixelFormatName(f.format), f.fps);
			t.say("camera", camera->description() + ": " + b);
			/* as the device has them (V4L2: read back from the driver), after the config's */
			t.say("camera", "controls: " + describeControls(camera->readControls()) +
						(cc.controls.any() ? " (asked: " + describeControls(cc.controls) + ")" : ""));
		}
	}

	double means[2] = {0, 0};
	for (int i = 0; i < 2; ++i) {
		int64_t shownAt = monotonicNowNs();
		if (projector) {
			const auto &m = projector->mode();
			auto img = testPattern(m.width, m.height, i == 0 ? 255 : 0);
			if (int r = projector->show({m.width, m.height, PixelFormat::Grey8, m.width, img.data()}, shownAt); r < 0) {
				t.failLine("projector", reason(r, projector->lastError()));
				projector.reset();
			} else {
				t.say("projector", std::string(i == 0 ? "bright" : "dark") + " pattern on screen " +
							   std::to_string((monotonicNowNs() - shownAt) / kNsPerUs) +
							   " us after its flip");
			}
		}
		if (camera) {
			Frame f;
			if (int r = camera->grab(shownAt, 3 * kNsPerS, f); r < 0) {
				t.failLine("camera", reason(r, camera->lastError()));
				camera.reset();
			} else {
				means[i] = meanOf(f);
				char b[160];
				std::snprintf(b, sizeof(b), "frame %llu, exposure began %.1f ms after the pattern, mean level %.1f",
					      (unsigned long long)f.sequence, double(f.timestampNs - shownAt) / 1e6, means[i]);
				t.say("camera", b);
			}
		}
	}
	if (camera && projector) {
		char b[128];
		std::snprintf(b, sizeof(b), "bright pattern %.1f vs dark %.1f: %s", means[0], means[1],
			      means[0] > means[1] + 10 ? "the camera sees the projector" : "no difference (aimed? lens cap?)");
		if (means[0] > means[1] + 10)
			t.say("camera", b);
		else
			t.failLine("camera", b);
	}
	if (projector)
		projector->close();
	if (camera)
		camera->close();
}

int runHwCheck(const HwCheckOptions &o)
{
	Tally t;
	StationConfigResult station;
	if (!o.config.empty()) {
		station = loadStationConfig(o.config);
		if (!station.status.ok()) {
			std::fprintf(stderr, "hw-check: %s\n", station.status.message().c_str());
			return station.status.exitCode();
		}
	}
	auto io = makeSystemV4l2Io();
	const auto sections = takeInventory(*io);
	std::string firstCamera, firstDisplay;
	for (const auto &s : sections) {
		for (const auto &l : s.lines)
			t.say(s.name, l);
		for (const auto &m : s.missing)
			t.missingLine(s.name, m);
		/* The drivers' choice: libcamera before V4L2, and the DRM card with a display connected. */
		if ((s.name == "libcamera" || s.name == "v4l2") && firstCamera.empty())
			firstCamera = s.preferred;
		if (s.name == "drm" && firstDisplay.empty())
			firstDisplay = s.preferred;
	}

	if (o.exercise) {
		const StationConfig *file = o.config.empty() ? nullptr : &station.config;
		exerciseLed(o, file, t);
		exerciseTurntable(o, file, t);
		exerciseButton(o, file, t);
		/* The command line's device, else the file's whole config as the daemon uses it (the
		 * virtual rig's is not hardware), else the first found. */
		auto pick = [&](auto config, const std::string &given, const auto *configured, const char *what,
				const std::string &found) {
			config.device = given.empty() ? found : given;
			if (!given.empty() || !configured)
				return config;
			if (configured->device == "sim") {
				t.say(what, "the virtual rig's in " + file->source.string() + ": the first found is checked");
				return config;
			}
			return *configured;
		};
		const CameraConfig camera = pick(CameraConfig{}, o.camera, file ? &file->camera : nullptr, "camera", firstCamera);
		const ProjectorConfig projector =
			pick(ProjectorConfig{}, o.projector, file ? &file->projector : nullptr, "projector", firstDisplay);
		exerciseDisplayAndCamera(camera, projector, t);
	}

	std::printf("hw-check: %d missing, %d failed\n", t.missing, t.failed);
	if (t.missing || t.failed)
		return Status(StatusCode::NotFound, "").exitCode();
	return 0;
}

} // namespace

void addHwCheckCommand(CLI::App &app, int &exitCode)
{
	auto options = std::make_shared<HwCheckOptions>();
	CLI::App *cmd = app.add_subcommand("hw-check", kHwCheckSummary);
	cmd->add_flag("--exercise", options->exercise, "blink the LED, turn the table, show a pattern, grab frames");
	cmd->add_option("--gpio-chip", options->gpioChip,
			"GPIO chip of the turntable, button and LED: a path, a number, a name or a label (pinctrl-rp1)")
		->capture_default_str();
	auto *config = cmd->add_option("--config", options->config,
				       "the daemon's station.toml: its turntable exercised as a scan drives it (lines, "
				       "speeds, realtime), its button, LED, camera and projector (--camera and "
				       "--projector still choose others)");
	std::vector<CLI::Option *> tableOptions;
	tableOptions.push_back(cmd->add_option("--step", options->step, "STEP line offset"));
	tableOptions.push_back(cmd->add_option("--dir", options->dir, "DIR line offset"));
	tableOptions.push_back(cmd->add_option("--enable", options->enable, "ENABLE line offset"));
	tableOptions.push_back(cmd->add_flag("--enable-active-low", options->enableActiveLow,
					     "ENABLE is active low (A4988, DRV8825, TMC2209)"));
	tableOptions.push_back(cmd->add_option("--home", options->home, "HOME switch line offset"));
	tableOptions.push_back(cmd->add_flag("--home-active-low", options->homeActiveLow, "the HOME switch pulls the line low"));
	tableOptions.push_back(cmd->add_option("--button", options->button, "button line offset (active low, pull-up)"));
	tableOptions.push_back(cmd->add_option("--led", options->led, "status LED line offset"));
	tableOptions.push_back(
		cmd->add_option("--full-steps", options->fullSteps, "motor full steps per revolution")->capture_default_str());
	tableOptions.push_back(cmd->add_option("--microsteps", options->microsteps, "driver microsteps")->capture_default_str());
	tableOptions.push_back(
		cmd->add_option("--gear", options->gear, "motor revolutions per table revolution")->capture_default_str());
	tableOptions.push_back(cmd->add_flag("--no-realtime", options->noRealtime,
					     "step without SCHED_FIFO and locked memory (a scan uses both)"));
	for (CLI::Option *opt : tableOptions)
		config->excludes(opt); // the file says how the table, button and LED are wired and driven
	cmd->add_option("--camera", options->camera, "camera device string (default: the first found)");
	cmd->add_option("--projector", options->projector, "projector device string (default: the first display)");
	cmd->callback([options, &exitCode] { exitCode = runHwCheck(*options); });
}

} // namespace relicscan::station

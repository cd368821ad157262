/* The Station in this process, on the virtual rig or with mock devices in place of some: the
 * button and the LED through the mock GPIO devices, device faults and a full disk. */
#include <gtest/gtest.h>

#include <cerrno>
#include <cstdlib>
#include <thread>

#include <sys/mount.h>

#include "relicscan/drivers/mock/mock_button.h"
#include "relicscan/drivers/mock/mock_status_led.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sim_calibration.h"
#include "relicscan/sim/sim_devices.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "station.h"
#include "station_config.h"
#include "test_data.h"
/* Last: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers after it. */
#include "daemon_harness.h"

namespace relicscan::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;
using drivers::LedPattern;
using station::Station;
using station::StationConfig;

bool waitFor(const std::function<bool()> &pred, std::chrono::milliseconds timeout)
{
	const auto until = std::chrono::steady_clock::now() + timeout;
	while (std::chrono::steady_clock::now() < until) {
		if (pred())
			return true;
		std::this_thread::sleep_for(10ms);
	}
	return pred();
}

class StationInProcess : public ::testing::Test
{
protected:
	void SetUp() override
	{
		std::string error;
		ASSERT_FALSE(rigCalibrationCache(error).empty()) << error;
		scene_ = tmp_.path() / "scene.toml";
		std::ofstream(scene_) << "[rig]\npreset = \"small\"\n[scan]\nviews = 2\n";
		sim::SceneResult sr = sim::loadScene(scene_);
		ASSERT_TRUE(sr.status.ok()) << sr.status.message();
		rig_ = sr.scene.rig;
	}

	/* The config, parsed by the daemon's own parser, with the given device strings. */
	StationConfig config(const std::string &turntable, const std::string &camera, const std::string &projector,
			     const fs::path &state)
	{
		std::ostringstream t;
		t << "[storage]\nstate_dir = \"" << state.string() << "\"\nmin_free_mb = 0\n"
		  << "[drivers]\nturntable = \"" << turntable << "\"\ncamera = \"" << camera << "\"\nprojector = \""
		  << projector << "\"\n[camera]\nwidth = " << rig_.camera.width << "\nheight = " << rig_.camera.height
		  << "\npixel_format = \"rgb8\"\n[projector]\nmode = \"" << rig_.projector.width << "x"
		  << rig_.projector.height << "\"\n[sim]\nscene = \"" << scene_.string() << "\"\n[scan]\nviews = 2\n";
		station::StationConfigResult r = station::parseStationConfig(t.str(), "test.toml");
		EXPECT_TRUE(r.status.ok()) << r.status.message() << "\n" << t.str();
		return r.config;
	}

	TempDir tmp_;
	fs::path scene_;
	sim::RigConfig rig_;
};

TEST_F(StationInProcess, ButtonStartsLongPressCancelsTheLedFollows)
{
	const fs::path state = tmp_.path() / "state";
	installRigCalibration(state);
	drivers::MockButton button; // outlive the station, which uses them
	drivers::MockStatusLed led;
	Station st(config("sim", "sim", "sim", state));
	st.useButtonAndLed(&button, &led);
	ASSERT_TRUE(st.start().ok());
	EXPECT_EQ(led.pattern(), LedPattern::On); // steady: idle

	button.push({drivers::ButtonEventType::Press, 0});
	ASSERT_TRUE(waitFor([&] { return st.state() == station::StationState::Capturing; }, 60s))
		<< st.status().dump();
	/* The LED follows the state right after it (it is set outside the station's lock). */
	EXPECT_TRUE(waitFor([&] { return led.pattern() == LedPattern::SlowBlink; }, 2s)); // working
	/* A short press while working changes nothing. */
	button.push({drivers::ButtonEventType::Press, 0});
	std::this_thread::sleep_for(300ms);
	EXPECT_TRUE(station::stationBusy(st.state()));

	button.push({drivers::ButtonEventType::LongPress, 0});
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 30s));
	EXPECT_EQ(st.state(), station::StationState::Cancelled);
	EXPECT_TRUE(waitFor([&] { return led.pattern() == LedPattern::On; }, 2s));
	EXPECT_TRUE(st.store().list().empty());
	EXPECT_TRUE(fs::is_empty(state / ".incoming"));

	/* The LED's record: on, slow blink while the scan ran, on again. */
	const auto calls = led.recorder().callNames();
	ASSERT_GE(calls.size(), 3u);
	EXPECT_NE(std::find_if(calls.begin(), calls.end(), [](const std::string &c) { return c.find("slow") != std::string::npos; }),
		  calls.end());
	st.shutdown();
	EXPECT_EQ(led.pattern(), LedPattern::Off);
}

TEST_F(StationInProcess, CalibrationOnDevicesWaitsForEachPlacementAndCancels)
{
	/* Not the virtual rig (a mock table): the calibration is the devices' own, with the user
	 * placing the board. No calibration yet, so a scan is refused first. */
	const fs::path state = tmp_.path() / "state";
	drivers::MockButton button;
	drivers::MockStatusLed led;
	Station st(config("mock", "sim", "sim", state));
	st.useButtonAndLed(&button, &led);
	ASSERT_TRUE(st.start().ok());
	const station::StationReply refused = st.startScan({});
	EXPECT_EQ(refused.httpStatus, 503);
	EXPECT_NE(refused.detail.find("calibrat"), std::string::npos) << refused.detail;
	EXPECT_EQ(st.continueCalibration().httpStatus, 409); // nothing waits

	ASSERT_EQ(st.startCalibration().httpStatus, 202);
	EXPECT_EQ(st.startScan({}).httpStatus, 409); // one job at a time
	auto waitingFor = [&](int placement) {
		return waitFor(
			[&] {
				const json s = st.status();
				return s["job"].is_object() && s["job"].value("waiting", false) &&
				       s["job"].value("placement", 0) == placement;
			},
			120s);
	};
	/* The projector's latency is measured first (the virtual projector's light is there at once),
	 * then the station waits for the board in placement 1, with the instruction. */
	ASSERT_TRUE(waitingFor(1)) << st.status().dump();
	const json s1 = st.status();
	EXPECT_EQ(s1["state"], "calibrating");
	EXPECT_EQ(s1["job"]["placements"], 7);
	EXPECT_NE(s1["job"]["instruction"].get<std::string>().find("placement 1 of 7"), std::string::npos);
	/* The button confirms the placement as "continue" does. */
	button.push({drivers::ButtonEventType::Press, 0});
	ASSERT_TRUE(waitingFor(2)) << st.status().dump();
	EXPECT_EQ(st.continueCalibration().httpStatus, 202);
	ASSERT_TRUE(waitFor([&] { return !st.status()["job"].value("waiting", true); }, 10s));
	ASSERT_TRUE(waitingFor(3)) << st.status().dump();
	/* A long press cancels while it waits. */
	button.push({drivers::ButtonEventType::LongPress, 0});
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 30s));
	EXPECT_EQ(st.state(), station::StationState::Cancelled);
	EXPECT_FALSE(st.status()["calibration"].value("present", true));
	EXPECT_TRUE(st.store().currentCalibration().empty());
}

TEST_F(StationInProcess, CalibrationOnDevicesByHandRecoversTheRigWithinItsBounds)
{
	/* The whole device calibration (latency, 7 placements placed by hand x 6 angles, decode,
	 * board observation, the final solve, the bounds, the install) on the virtual rig's devices:
	 * the test stands the board where each instruction says, as a person would. The result
	 * against the rig's truth. */
	const fs::path state = tmp_.path() / "state";
	StationConfig c = config("sim", "sim", "sim", state);
	sim::SceneResult sr = sim::loadScene(scene_);
	ASSERT_TRUE(sr.status.ok());
	const sim::BoardConfig &b = sr.scene.board;
	ASSERT_EQ(c.calibration.boardCols, b.cols) << "the config's default board is the rig's";
	ASSERT_EQ(c.calibration.boardRows, b.rows);
	ASSERT_EQ(c.calibration.squareMm, b.squareMm);
	ASSERT_EQ(c.calibration.liftMm, b.liftMm);
	Station st(c);
	st.calibrateRigByHand(true);
	ASSERT_TRUE(st.start().ok()); // no calibration yet: it starts one, waiting for the board
	const std::shared_ptr<sim::SimWorld> world = sim::simWorld();
	ASSERT_NE(world, nullptr);
	const std::vector<sim::BoardPlacement> placements = sim::defaultBoardPlacements();
	for (size_t p = 0; p < placements.size(); ++p) {
		ASSERT_TRUE(waitFor(
			[&] {
				const json s = st.status();
				return s["job"].is_object() && s["job"].value("waiting", false) &&
				       s["job"].value("placement", 0) == static_cast<int>(p) + 1;
			},
			300s))
			<< st.status().dump();
		const sim::BoardPlacement &bp = placements[p];
		sim::Subject board;
		board.kind = sim::Subject::Kind::Board;
		board.boardTiltDeg = bp.tiltDeg;
		board.boardOffsetMm = bp.offsetMm;
		board.boardYawDeg = bp.yawDeg;
		world->setSubject(board);
		ASSERT_EQ(st.continueCalibration().httpStatus, 202);
	}
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 600s)) << st.status().dump();
	world->setSubject({});
	const json s = st.status();
	ASSERT_EQ(st.state(), station::StationState::Done) << s.dump();
	ASSERT_TRUE(s["calibration"].value("present", false)) << s.dump();
	/* Each pose's frames at one exposure, metered and locked (the latency's on the clear plate,
	 * then each placement's on its board) and recorded: on the sim camera's own auto exposure the
	 * levels drifted between the patterns (axis line 0.203 mm, plate point 0.323 mm). */
	ASSERT_TRUE(s["calibration"].contains("exposure")) << s.dump();
	const json &exposures = s["calibration"]["exposure"];
	std::printf("by hand: exposures %s\n", exposures.dump().c_str());
	ASSERT_EQ(exposures.size(), placements.size() + 1) << exposures.dump();
	for (size_t k = 0; k < exposures.size(); ++k) {
		EXPECT_EQ(exposures[k].value("placement", -1), static_cast<int>(k));
		EXPECT_GT(exposures[k].value("exposure_us", 0.0), 0.0);
		EXPECT_GT(exposures[k].value("white_p99", 0.0), 150.0) << exposures.dump();
		EXPECT_LT(exposures[k].value("white_p99", 255.0), 250.0) << exposures.dump();
	}

	const sl::CalibrationReadResult got = sl::readCalibration(st.store().currentCalibration());
	ASSERT_TRUE(got.status.ok()) << got.status.message();
	const sl::Calibration &cal = got.calibration;
	const sim::VirtualRig rig(sr.scene);
	const sl::Calibration truth = rig.trueCalibration();
	std::printf("by hand: rms camera %.3f px, projector %.3f px, stereo %.3f px\n", cal.rmsCamera, cal.rmsProjector,
		    cal.rmsStereo);
	/* The rig calibrated by calibrateSim reaches 0.5 % and 0.05 deg (calibration_sim_test); by
	 * hand the same poses go through the devices (the camera's own noise per frame). */
	EXPECT_NEAR(cal.camera.fx / truth.camera.fx, 1.0, 0.01);
	EXPECT_NEAR(cal.camera.fy / truth.camera.fy, 1.0, 0.01);
	EXPECT_NEAR(cal.projector.fx / truth.projector.fx, 1.0, 0.01);
	ASSERT_TRUE(cal.hasAxis);
	const Eigen::Vector3d ta = rig.axisDirectionCamera(), tp = rig.axisPointCamera();
	const double angDeg = std::acos(std::clamp(cal.axisDirection.dot(ta), -1.0, 1.0)) * 180.0 / M_PI;
	const Eigen::Vector3d d = cal.axisPoint - tp;
	std::printf("by hand: fx %.4f, fy %.4f, projector fx %.4f of the truth; axis %.4f deg, line %.4f mm, plate point "
		    "%.4f mm\n",
		    cal.camera.fx / truth.camera.fx, cal.camera.fy / truth.camera.fy, cal.projector.fx / truth.projector.fx,
		    angDeg, (d - d.dot(ta) * ta).norm(), d.norm());
	EXPECT_LE(angDeg, 0.1);
	EXPECT_LE((d - d.dot(ta) * ta).norm(), 0.2) << "axis line offset, mm";
	EXPECT_LE(d.norm(), 0.3) << "plate point, mm (the board's lift_mm puts it)";
	/* A scan on it works. */
	ASSERT_EQ(st.startScan({}).httpStatus, 202);
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 600s)) << st.status().dump();
	EXPECT_EQ(st.state(), station::StationState::Done) << st.status().dump();
}

TEST_F(StationInProcess, AJobThatFailsAtOnceLeavesTheStationFreeForTheNext)
{
	/* A turntable that refuses its first call ends a calibration or a scan at once: the job's
	 * end must not be overwritten by the start's own "calibrating" or "homing" (which left the
	 * station busy with no job, refusing everything after). The start waits, once the job's
	 * thread runs, until the job has ended: the order that lost the race, on every run. */
	const fs::path state = tmp_.path() / "state";
	installRigCalibration(state);
	drivers::MockButton button;
	drivers::MockStatusLed led;
	Station st(config("mock:fail-after=0", "sim", "sim", state));
	st.useButtonAndLed(&button, &led);
	int hookRuns = 0;
	st.setJobStartedHookForTest([&] {
		hookRuns++;
		EXPECT_TRUE(waitFor([&] { return st.status()["job"].is_null(); }, 30s)) << st.status().dump();
	});
	ASSERT_TRUE(st.start().ok());
	for (int k = 0; k < 3; k++) {
		SCOPED_TRACE(k);
		const station::StationReply c = st.startCalibration();
		ASSERT_EQ(c.httpStatus, 202) << c.detail << " " << st.status().dump();
		EXPECT_EQ(st.state(), station::StationState::Failed) << st.status().dump();
		EXPECT_EQ(st.status()["last_error"]["error"], "turntable") << st.status().dump();
		const station::StationReply s = st.startScan({});
		ASSERT_EQ(s.httpStatus, 202) << s.detail << " " << st.status().dump();
		EXPECT_EQ(st.state(), station::StationState::Failed) << st.status().dump();
		EXPECT_EQ(st.status()["last_error"]["error"], "turntable") << st.status().dump();
	}
	EXPECT_EQ(hookRuns, 6);
}

struct Fault {
	const char *turntable, *camera, *projector;
	const char *device; // what last_error names
};

class StationFaults : public StationInProcess, public ::testing::WithParamInterface<Fault>
{
};

TEST_P(StationFaults, AFaultFailsTheScanWithItsReasonTheLedShowsItNothingIsStored)
{
	const Fault f = GetParam();
	const fs::path state = tmp_.path() / "state";
	installRigCalibration(state);
	drivers::MockButton button; // outlive the station, which uses them
	drivers::MockStatusLed led;
	Station st(config(f.turntable, f.camera, f.projector, state));
	st.useButtonAndLed(&button, &led);
	ASSERT_TRUE(st.start().ok());
	const station::StationReply r = st.startScan({});
	ASSERT_EQ(r.httpStatus, 202) << r.detail;
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 120s));
	EXPECT_EQ(st.state(), station::StationState::Failed);
	const json s = st.status();
	EXPECT_EQ(s["last_error"]["error"], f.device) << s.dump();
	EXPECT_FALSE(s["last_error"]["detail"].get<std::string>().empty());
	EXPECT_TRUE(waitFor([&] { return led.pattern() == LedPattern::FastBlink; }, 2s)); // failed, until the next press
	EXPECT_TRUE(st.store().list().empty());
	EXPECT_TRUE(fs::is_empty(state / ".incoming"));
	/* The press acknowledges the fault; the station is idle, and takes the next press as a scan. */
	button.push({drivers::ButtonEventType::Press, 0});
	ASSERT_TRUE(waitFor([&] { return led.pattern() == LedPattern::On; }, 5s));
	EXPECT_FALSE(station::stationBusy(st.state()));
}

INSTANTIATE_TEST_SUITE_P(Devices, StationFaults,
			 ::testing::Values(Fault{"mock:stall", "sim", "sim", "turntable"},
					   Fault{"sim", "mock:fail-after=12", "sim", "camera"},
					   Fault{"sim", "sim", "mock:fail-after=5", "projector"}),
			 [](const auto &info) { return std::string(info.param.device); });

TEST_F(StationInProcess, ADiskThatFillsUpFailsTheScanCleanly)
{
	/* A 600 KiB file system as the state dir: the scan starts and runs out of space writing. */
	const fs::path state = tmp_.path() / "small-disk";
	fs::create_directories(state);
	if (::mount("tmpfs", state.c_str(), "tmpfs", 0, "size=600k") != 0)
		GTEST_SKIP() << "cannot mount a small tmpfs here (" << std::strerror(errno) << "): needs root";
	struct Unmount {
		fs::path p;
		~Unmount() { ::umount2(p.c_str(), MNT_DETACH); }
	} unmount{state};
	installRigCalibration(state);
	Station st(config("sim", "sim", "sim", state));
	ASSERT_TRUE(st.start().ok());
	const station::StationReply r = st.startScan({});
	ASSERT_EQ(r.httpStatus, 202) << r.detail;
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 120s));
	EXPECT_EQ(st.state(), station::StationState::Failed);
	const json s = st.status();
	EXPECT_EQ(s["last_error"]["error"], "storage") << s.dump();
	EXPECT_TRUE(st.store().list().empty());
	EXPECT_TRUE(fs::is_empty(state / ".incoming"));
	EXPECT_TRUE(fs::exists(state / "calibration" / "current.yml"));
}

} // namespace
} // namespace relicscan::test

namespace relicscan::test {
namespace {

/* A find's label card as printed: the QR code of its text, 8 px a module, 4 modules of white. */
std::shared_ptr<const sl::Image> labelCard(const std::string &text)
{
	const station::QrMatrix q = station::encodeQr(text);
	EXPECT_TRUE(q.status.ok()) << q.status.message();
	constexpr int kPx = 8;
	auto img = std::make_shared<sl::Image>((q.size + 8) * kPx, (q.size + 8) * kPx, 1, 255);
	for (int y = 0; y < q.size * kPx; ++y)
		for (int x = 0; x < q.size * kPx; ++x)
			if (q.at(x / kPx, y / kPx))
				img->row(y + 4 * kPx)[x + 4 * kPx] = 0;
	return img;
}

TEST_F(StationInProcess, AFindsLabelHeldUpToTheCameraFillsTheRecordTheScanStoresIt)
{
	/* The label is a card in the virtual rig's scene, before the relic, lit by the projector's
	 * white and seen by the station's own camera driver (noise, blur, shading): its QR code gives
	 * the record; a scan started with it stores it, and the last site, trench and operator are
	 * what the next scan gets. */
	const fs::path state = tmp_.path() / "state";
	installRigCalibration(state);
	Station st(config("sim", "sim", "sim", state));
	ASSERT_TRUE(st.start().ok());
	const std::shared_ptr<sim::SimWorld> world = sim::simWorld();
	ASSERT_NE(world, nullptr);
	station::StationReply none = st.readLabel();
	EXPECT_EQ(none.httpStatus, 404) << none.detail; // the relic alone: no code
	EXPECT_EQ(none.error, "no_label");

	const station::FindRecord fields = {{"site", "KH-2026"}, {"trench", "B"}, {"context", "1043"},
					    {"find", "1043-17"}, {"material", "pottery"}};
	sim::Subject card;
	card.kind = sim::Subject::Kind::Label;
	card.label = labelCard(station::formatLabel(fields));
	card.labelWidthMm = 60.0;
	card.labelDistanceMm = 250.0;
	card.labelTiltDeg = 12.0;
	world->setSubject(card);
	const station::StationReply read = st.readLabel();
	ASSERT_EQ(read.httpStatus, 200) << read.error << ": " << read.detail;
	EXPECT_EQ(read.body["record"], json(fields));

	card.label = labelCard("https://example.org/not-a-label");
	world->setSubject(card);
	const station::StationReply other = st.readLabel();
	EXPECT_EQ(other.httpStatus, 422) << other.detail;
	EXPECT_NE(other.detail.find("not a find label"), std::string::npos) << other.detail;
	world->setSubject({});

	station::ScanRequest req;
	req.record = read.body["record"].get<station::FindRecord>();
	req.record["operator"] = "A. Okafor";
	const station::StationReply started = st.startScan(req);
	ASSERT_EQ(started.httpStatus, 202) << started.detail;
	ASSERT_TRUE(waitFor([&] { return !station::stationBusy(st.state()); }, 600s)) << st.status().dump();
	ASSERT_EQ(st.state(), station::StationState::Done) << st.status().dump();
	station::RecordFile stored;
	ASSERT_TRUE(station::readRecord(st.store().scanDir(started.id), stored).ok());
	EXPECT_EQ(stored.record, req.record);
	EXPECT_EQ(stored.original, req.record);
	EXPECT_TRUE(stored.log.empty());
	EXPECT_TRUE(st.store().verify(started.id).ok());
	const station::FindRecord last = {{"site", "KH-2026"}, {"trench", "B"}, {"operator", "A. Okafor"}};
	EXPECT_EQ(st.lastUsedRecord(), last);
	st.shutdown();
}

} // namespace
} // namespace relicscan::test

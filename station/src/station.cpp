#include "station.h"
#include "archive_sync.h"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <list>

#include <malloc.h>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/log.h"
#include "relicscan/drivers/factory.h"
#include "relicscan/drivers/projector_latency.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sim_calibration.h"
#include "relicscan/sim/sim_devices.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibrate_projector.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/exposure_plan.h"
#include "relicscan/sl/pattern_set.h"
#include "relicscan/sl/procam_calibration.h"
#include "relicscan/sl/reflectance.h"
#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/unfold.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "scan_job.h"

#ifndef RELICSCAN_VERSION
#define RELICSCAN_VERSION "0.0.0"
#endif

namespace relicscan::station {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

std::string isoNow()
{
	const auto now = std::chrono::system_clock::now();
	const std::time_t t = std::chrono::system_clock::to_time_t(now);
	std::tm tm{};
	gmtime_r(&t, &tm);
	char buf[32];
	std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
	return buf;
}

std::string compactNow()
{
	const std::time_t t = std::time(nullptr);
	std::tm tm{};
	gmtime_r(&t, &tm);
	char buf[32];
	std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", &tm);
	return buf;
}

StationReply reply(int httpStatus, std::string error = {}, std::string detail = {})
{
	StationReply r;
	r.httpStatus = httpStatus;
	r.error = std::move(error);
	r.detail = std::move(detail);
	return r;
}

/* The device a failure names ("camera: grab ... failed: ..."), else the job's kind. */
std::string failedPart(const std::string &message, const std::string &fallback)
{
	for (const char *d : {"turntable", "camera", "projector", "button", "status LED"})
		if (message.rfind(std::string(d) + ":", 0) == 0)
			return d;
	if (message.find("No space") != std::string::npos || message.find("ENOSPC") != std::string::npos)
		return "storage";
	return fallback;
}

/* Bounds a calibration must meet to be used (px, mm). */
constexpr double kMaxRmsCameraPx = 1.0;
constexpr double kMaxRmsProjectorPx = 1.5;
constexpr double kMaxRmsStereoPx = 2.0;
constexpr double kMaxAxisRmsMm = 1.0;

json calibrationFigures(const sl::ProcamCalibrationResult &c)
{
	return {{"rms_camera", c.calibration.rmsCamera},
		{"rms_projector", c.calibration.rmsProjector},
		{"rms_stereo", c.calibration.rmsStereo},
		{"axis_rms_mm", c.axisRmsMm},
		{"poses", c.posesUsed},
		{"projector_points", c.projectorPoints}};
}

/* A calibration past any of the bounds is refused, with its figures and the bounds. */
Status checkCalibrationBounds(const sl::ProcamCalibrationResult &c)
{
	if (c.calibration.rmsCamera > kMaxRmsCameraPx || c.calibration.rmsProjector > kMaxRmsProjectorPx ||
	    c.calibration.rmsStereo > kMaxRmsStereoPx || c.axisRmsMm > kMaxAxisRmsMm) {
		char buf[256];
		std::snprintf(buf, sizeof buf,
			      "calibration refused: rms camera %.3f px (max %.1f), projector %.3f px (max %.1f), stereo %.3f px "
			      "(max %.1f), axis %.3f mm (max %.1f)",
			      c.calibration.rmsCamera, kMaxRmsCameraPx, c.calibration.rmsProjector, kMaxRmsProjectorPx,
			      c.calibration.rmsStereo, kMaxRmsStereoPx, c.axisRmsMm, kMaxAxisRmsMm);
		return {StatusCode::BadInput, buf};
	}
	return {};
}

/* What the user is asked to do for placement p of the board. */
std::string placementInstruction(const std::vector<sim::BoardPlacement> &placements, int p)
{
	const sim::BoardPlacement &bp = placements[static_cast<size_t>(p)];
	const int nPlacements = static_cast<int>(placements.size());
	char buf[256];
	std::snprintf(buf, sizeof buf,
		      "placement %d of %d: stand the board on the turntable %.0f mm %s of the centre, %.0f mm %s "
		      "the camera, tilted %.0f deg %s",
		      p + 1, nPlacements, std::abs(bp.offsetMm.y()), bp.offsetMm.y() >= 0 ? "left" : "right",
		      std::abs(bp.offsetMm.x()), bp.offsetMm.x() >= 0 ? "towards" : "away from", std::abs(bp.tiltDeg),
		      bp.tiltDeg >= 0 ? "back" : "forward");
	return std::string(buf);
}

/* A device's failure with the device's own words after the error's name (a control the camera
 * lacks, a busy connector), as a scan reports them. */
Status deviceFailure(const drivers::Device &device, const char *what, int e)
{
	std::string m = std::string(what) + drivers::errorName(e);
	if (!device.lastError().empty())
		m += ": " + device.lastError();
	return Status{StatusCode::IoError, m};
}

/* A calibration's turn of the table that failed: the cancel when it stopped the table, else the
 * turntable's error. */
Status rotateFailure(bool cancelled, int e)
{
	return cancelled ? cancelledStatus("calibration")
			 : Status{StatusCode::IoError, "turntable: rotate failed: " + drivers::errorName(e)};
}

/* Shows a pattern and grabs the first frame exposed after it as grey (an RGB camera's colour kept
 * in rgbOut; a grey camera's leaves it empty). */
Status showAndGrab(drivers::Projector &projector, drivers::Camera &camera, const sl::Image &img, sl::Image &g,
		   sl::Image *rgbOut)
{
	const drivers::ImageView iv{static_cast<uint32_t>(img.width), static_cast<uint32_t>(img.height),
				    drivers::PixelFormat::Grey8, static_cast<uint32_t>(img.width), img.data.data()};
	int64_t shownAt = 0;
	if (int e = projector.show(iv, shownAt); e < 0)
		return {StatusCode::IoError, "projector: show failed: " + drivers::errorName(e)};
	drivers::Frame f;
	if (int e = camera.grab(shownAt, 5'000'000'000, f); e < 0)
		return {StatusCode::IoError, "camera: grab failed: " + drivers::errorName(e)};
	/* A grey camera's frame is not copied as its colour only to be dropped. */
	const bool rgb = f.format == drivers::PixelFormat::Rgb8;
	if (Status s = frameToImages(f, g, rgb ? rgbOut : nullptr); !s.ok())
		return s;
	if (rgbOut && !rgb)
		*rgbOut = {};
	return {};
}

} // namespace

const char *stationStateName(StationState state)
{
	switch (state) {
	case StationState::Idle:
		return "idle";
	case StationState::Homing:
		return "homing";
	case StationState::Capturing:
		return "capturing";
	case StationState::Reconstructing:
		return "reconstructing";
	case StationState::Merging:
		return "merging";
	case StationState::Unfolding:
		return "unfolding";
	case StationState::Saving:
		return "saving";
	case StationState::Calibrating:
		return "calibrating";
	case StationState::Done:
		return "done";
	case StationState::Failed:
		return "failed";
	case StationState::Cancelled:
		return "cancelled";
	}
	return "unknown";
}

bool stationBusy(StationState s)
{
	return s != StationState::Idle && s != StationState::Done && s != StationState::Failed &&
	       s != StationState::Cancelled;
}

/* The devices, made once at start. */
struct Station::Devices {
	std::shared_ptr<sim::SimWorld> world; // the virtual rig's world, when any device is "sim"
	bool rig = false;                     // every device is the virtual rig's
	sim::SceneConfig scene;
	std::unique_ptr<drivers::Turntable> table;
	std::unique_ptr<drivers::Camera> camera;
	std::unique_ptr<drivers::Projector> projector;
	std::unique_ptr<drivers::Button> button;
	std::unique_ptr<drivers::StatusLed> led;
	sl::PatternSet patterns;      // what a scan shows
	sl::PatternSet calibPatterns; // with rows, for calibration
	drivers::CameraFormat cameraFormat;
	double decodeGamma = 1.0;
	double plateRadiusMm = 0.0;
	sl::Calibration calibration;
};

/* A scan's Unfolder, kept so that the dial redoes only what changed. */
struct Station::CachedUnfolder {
	std::string id;
	std::shared_ptr<unfold::Unfolder> unfolder;
	std::shared_ptr<std::mutex> lock; // an Unfolder runs one request at a time
	int rows = 20, cols = 36;         // the scan's own grid
	bool ownAxis = false;             // a sherd's scan: unfolded about its own axis (manifest unfold.axis "auto")
};

/* The Unfolders of the last scans looked at. */
struct Station::UnfolderCache {
	using Entry = CachedUnfolder;
	std::mutex mutex;
	std::list<Entry> entries; // most recent first
	size_t capacity = 2;
};

Station::Station(StationConfig config)
	: config_(std::move(config)), devices_(std::make_unique<Devices>()), cache_(std::make_unique<UnfolderCache>())
{
}

Station::~Station()
{
	shutdown();
}

const StationConfig &Station::config() const
{
	return config_;
}

void Station::useButtonAndLed(drivers::Button *button, drivers::StatusLed *led)
{
	button_ = button;
	led_ = led;
}

void Station::calibrateRigByHand(bool byHand)
{
	rigByHand_ = byHand;
}

Status Station::start()
{
	auto log = log::category("station");
	if (Status st = store_.open(config_.storage.stateDir); !st.ok())
		return st;
	for (const std::string &left : store_.removedLeftovers())
		log->warn("removed an unfinished write from an earlier run: {}", left);
	/* An interrupted record edit is finished or undone before the archive reads a manifest. */
	if (const int n = recoverRecordEdits(config_.storage.stateDir / "scans"); n > 0)
		log->warn("finished or undid the interrupted record edits of {} scan(s)", n);
	if (config_.archive.enabled) {
		archive_ = std::make_unique<ArchiveSync>(store_, config_);
		if (Status st = archive_->start(); !st.ok())
			return {st.code(), "[archive]: " + st.message()};
	}

	Devices &d = *devices_;
	const StationConfig::Drivers &dc = config_.drivers;
	const bool anySim = dc.turntable == "sim" || dc.camera == "sim" || dc.projector == "sim";
	d.rig = config_.onVirtualRig();
	if (anySim) {
		if (config_.sim.scene.empty()) {
			d.scene = sim::defaultScene();
		} else {
			sim::SceneResult sr = sim::loadScene(config_.sim.scene);
			if (!sr.status.ok())
				return {sr.status.code(), "[sim] scene: " + sr.status.message()};
			d.scene = std::move(sr.scene);
		}
		d.world = std::make_shared<sim::SimWorld>(d.scene);
		sim::setSimWorld(d.world);
		if (int e = sim::registerSimBackends(); e < 0 && e != -EEXIST)
			return {StatusCode::Internal, "registering the virtual rig's devices: " + drivers::errorName(e)};
		const sim::RigConfig &rig = d.scene.rig;
		d.cameraFormat = {static_cast<uint32_t>(rig.camera.width), static_cast<uint32_t>(rig.camera.height),
				  drivers::PixelFormat::Rgb8, 15.0};
		d.decodeGamma = 1.0 / rig.cameraGamma;
		d.plateRadiusMm = rig.plateRadiusMm;
	}
	if (!d.rig)
		d.cameraFormat = config_.camera.format;

	drivers::TurntableConfig tc = config_.turntable;
	if (dc.turntable == "sim")
		tc.stepper.microsteps = 256; // 0.007 deg steps on the virtual table
	auto table = drivers::createTurntable(tc);
	if (!table)
		return {StatusCode::NotFound, "turntable " + config_.drivers.turntable + ": " + table.message()};
	d.table = std::move(*table);
	auto camera = drivers::createCamera(config_.camera);
	if (!camera)
		return {StatusCode::NotFound, "camera " + config_.drivers.camera + ": " + camera.message()};
	d.camera = std::move(*camera);
	auto projector = drivers::createProjector(config_.projector);
	if (!projector)
		return {StatusCode::NotFound, "projector " + config_.drivers.projector + ": " + projector.message()};
	d.projector = std::move(*projector);
	if (button_ || led_) {
		/* given by useButtonAndLed() */
	} else if (config_.buttonWired) {
		auto button = drivers::createButton(config_.button);
		if (!button)
			return {StatusCode::NotFound, "button " + config_.drivers.button + ": " + button.message()};
		d.button = std::move(*button);
	}
	if (!led_ && !button_ && config_.ledWired) {
		auto led = drivers::createStatusLed(config_.led);
		if (!led)
			return {StatusCode::NotFound, "led " + config_.drivers.led + ": " + led.message()};
		d.led = std::move(*led);
	}
	if (!button_)
		button_ = d.button.get();
	if (!led_)
		led_ = d.led.get();

	if (Status st = makePatternSets(); !st.ok())
		return st;

	if (Status st = loadCalibration(); !st.ok())
		log->warn("no usable calibration: {}", st.message());

	if (led_) {
		if (int e = led_->set(drivers::LedPattern::On); e < 0)
			log->warn("status LED: {}", drivers::errorName(e));
	}
	if (button_)
		buttonThread_ = std::thread([this] { buttonLoop(); });

	log->info("station ready: turntable {}, camera {}, projector {}, button {}, led {}, state {}",
		  d.table->description(), d.camera->description(), d.projector->description(),
		  button_ ? button_->description() : "none", led_ ? led_->description() : "none",
		  config_.storage.stateDir.string());
	if (d.rig && !hasCalibration_) {
		log->info("the virtual rig has no calibration yet: calibrating it now");
		StationReply r = startCalibration();
		if (r.httpStatus >= 400)
			return {StatusCode::Internal, "calibration: " + r.detail};
	}
	return {};
}

/* The patterns are the projector's size: on the rig its configured one, else the mode the display
 * gives (opened once here, which also proves the projector is there). A scan's set, and the
 * calibration's with rows. */
Status Station::makePatternSets()
{
	Devices &d = *devices_;
	sl::PatternSetOptions po;
	if (d.rig) {
		po = sim::rigPatternOptions(d.scene.rig, false);
	} else {
		if (int e = d.projector->open(); e < 0)
			return {StatusCode::NotFound, "projector " + config_.drivers.projector + ": open failed: " +
							      drivers::errorName(e) + ": " + d.projector->lastError()};
		po.projectorWidth = static_cast<int>(d.projector->mode().width);
		po.projectorHeight = static_cast<int>(d.projector->mode().height);
		int64_t t = 0;
		(void)d.projector->blank(t);
		d.projector->close();
	}
	auto ps = sl::makePatternSet(po);
	if (!ps.status.ok())
		return ps.status;
	d.patterns = std::move(ps.set);
	po.rows = true;
	auto cps = sl::makePatternSet(po);
	if (!cps.status.ok())
		return cps.status;
	d.calibPatterns = std::move(cps.set);
	return {};
}

Status Station::loadCalibration()
{
	const fs::path file = store_.currentCalibration();
	if (file.empty())
		return {StatusCode::NotFound, "no calibration/current.yml"};
	sl::CalibrationReadResult cr = sl::readCalibration(file);
	if (!cr.status.ok())
		return cr.status;
	if (!cr.calibration.hasAxis)
		return {StatusCode::BadInput, file.string() + " has no turntable axis"};
	if (cr.calibration.camera.width != static_cast<int>(devices_->cameraFormat.width) ||
	    cr.calibration.camera.height != static_cast<int>(devices_->cameraFormat.height) ||
	    cr.calibration.projector.width != devices_->patterns.projectorWidth() ||
	    cr.calibration.projector.height != devices_->patterns.projectorHeight())
		return {StatusCode::BadInput, file.string() + " is for another camera or projector size than the station's"};
	json figures;
	(void)store_.readCalibrationInfo(figures);
	std::lock_guard lock(mutex_);
	devices_->calibration = cr.calibration;
	hasCalibration_ = true;
	calibrationInfo_ = figures.is_object() ? figures : json::object();
	calibrationInfo_["file"] = "calibration/current.yml";
	calibrationInfo_["rms_camera"] = cr.calibration.rmsCamera;
	calibrationInfo_["rms_projector"] = cr.calibration.rmsProjector;
	calibrationInfo_["rms_stereo"] = cr.calibration.rmsStereo;
	/* Frames count as fresh only once the light of a pattern has reached the relic. */
	if (devices_->projector && calibrationInfo_.contains("projector_latency_ns") &&
	    calibrationInfo_["projector_latency_ns"].is_number_integer())
		devices_->projector->setLatencyNs(calibrationInfo_["projector_latency_ns"].get<int64_t>());
	return {};
}

void Station::shutdown()
{
	if (stopping_.exchange(true))
		return;
	(void)cancel();
	placementCv_.notify_all();
	if (jobThread_.joinable())
		jobThread_.join();
	if (buttonThread_.joinable())
		buttonThread_.join();
	if (archive_)
		archive_->stop();
	if (led_)
		(void)led_->set(drivers::LedPattern::Off);
	if (devices_ && devices_->world)
		sim::setSimWorld(nullptr);
}

/* ---- state and events ------------------------------------------------------------------ */

void Station::setState(StationState state, const std::string &stage)
{
	json doc;
	{
		std::lock_guard lock(mutex_);
		state_ = state;
		if (job_.is_object() && !stage.empty())
			job_["stage"] = stage;
		doc = statusLocked();
	}
	updateLed();
	emit("state", doc);
}

void Station::progress(const std::string &stage, int view, int views, double percent)
{
	json p;
	{
		std::lock_guard lock(mutex_);
		if (!job_.is_object())
			return;
		job_["stage"] = stage;
		job_["view"] = view;
		job_["views"] = views;
		job_["percent"] = std::round(percent * 10.0) / 10.0;
		p = {{"kind", job_["kind"]}, {"id", job_["id"]}, {"stage", stage}, {"view", view}, {"views", views},
		     {"percent", job_["percent"]}};
	}
	emit("progress", p);
}

void Station::emit(const std::string &event, const json &data)
{
	std::lock_guard lock(listenersMutex_);
	for (auto &[token, listener] : listeners_)
		listener(event, data);
}

int Station::subscribe(Listener listener)
{
	json first;
	{
		std::lock_guard lock(mutex_);
		first = statusLocked();
	}
	std::lock_guard lock(listenersMutex_);
	const int token = nextListener_++;
	listener("state", first); // a client that connects mid-scan gets the current state first
	listeners_[token] = std::move(listener);
	return token;
}

void Station::unsubscribe(int token)
{
	std::lock_guard lock(listenersMutex_);
	listeners_.erase(token);
}

json Station::status() const
{
	std::lock_guard lock(mutex_);
	return statusLocked();
}

StationState Station::state() const
{
	std::lock_guard lock(mutex_);
	return state_;
}

std::string Station::currentScanId() const
{
	std::lock_guard lock(mutex_);
	return currentScan_;
}

json Station::statusLocked() const
{
	json s;
	s["state"] = stationStateName(state_);
	s["job"] = job_;
	s["last_error"] = lastError_;
	const Devices &d = *devices_;
	s["devices"] = {{"turntable", d.table ? d.table->description() : config_.drivers.turntable},
			{"camera", d.camera ? d.camera->description() : config_.drivers.camera},
			{"projector", d.projector ? d.projector->description() : config_.drivers.projector},
			{"button", button_ ? button_->description() : "none"},
			{"led", led_ ? led_->description() : "none"},
			{"virtual_rig", d.rig}};
	json c = hasCalibration_ ? calibrationInfo_ : json::object();
	c["present"] = hasCalibration_;
	s["calibration"] = c;
	s["free_mb"] = store_.stateDir().empty() ? 0 : store_.freeMb();
	s["archive"] = archive_ ? archive_->status() : json(nullptr);
	s["version"] = RELICSCAN_VERSION;
	return s;
}

std::string Station::statusLine() const
{
	std::lock_guard lock(mutex_);
	std::string line = stationStateName(state_);
	if (job_.is_object()) {
		/* "capturing scan 20261216-141502-00: view 3/24", "calibrating: placement 2/7 (waiting for the board)" */
		const std::string stage = job_.value("stage", std::string());
		if (job_.value("kind", std::string()) == "scan") {
			line += " scan " + job_.value("id", std::string());
			if (stage == "capturing")
				line += ": view " + std::to_string(job_.value("view", 0)) + "/" + std::to_string(job_.value("views", 0));
		} else if (job_.contains("placement")) {
			line += ": placement " + std::to_string(job_.value("placement", 0)) + "/" +
				std::to_string(job_.value("placements", 0));
			if (job_.value("waiting", false))
				line += " (waiting for the board)";
		}
	} else if (lastError_.is_object() && state_ == StationState::Failed) {
		line += ": " + lastError_.value("detail", std::string());
	}
	return line;
}

void Station::updateLed()
{
	if (!led_)
		return;
	drivers::LedPattern p;
	{
		std::lock_guard lock(mutex_);
		p = stationBusy(state_) ? drivers::LedPattern::SlowBlink
		    : ledFault_         ? drivers::LedPattern::FastBlink
					: drivers::LedPattern::On;
	}
	std::lock_guard ledLock(ledMutex_);
	if (led_->pattern() == p)
		return;
	if (int e = led_->set(p); e < 0)
		log::category("station")->warn("status LED: {}", drivers::errorName(e));
}

void Station::finishJob(const Status &status, const std::string &kind)
{
	auto log = log::category("station");
	json err, doc;
	{
		/* The end state and the job's end in one step: no one sees a job gone and a stage left. */
		std::lock_guard lock(mutex_);
		if (status.ok()) {
			state_ = StationState::Done;
		} else if (isCancelled(status) || cancel_) {
			state_ = StationState::Cancelled;
		} else {
			state_ = StationState::Failed;
			lastError_ = {{"error", failedPart(status.message(), kind)}, {"detail", status.message()}, {"at", isoNow()}};
			err = lastError_;
			ledFault_ = true;
		}
		job_ = nullptr;
		currentScan_.clear();
		cancel_ = false;
		doc = statusLocked();
	}
	if (status.ok())
		log->info("{} done", kind);
	else if (isCancelled(status))
		log->info("{} cancelled", kind);
	else
		log->error("{} failed: {}", kind, status.message());
	/* The scan's large buffers (views, the merged cloud, the unfold's images) go back to the
	 * system: the daemon's memory stays what one job needs. */
	malloc_trim(0);
	updateLed();
	if (!err.is_null())
		emit("error", {{"error", err["error"]}, {"detail", err["detail"]}});
	emit("state", doc);
}

/* ---- jobs ------------------------------------------------------------------------------ */

StationReply Station::startScan(const ScanRequest &request)
{
	if (request.views && (*request.views < 1 || *request.views > 360))
		return reply(400, "invalid_field", "views must be in 1..360");
	if (request.rows && (*request.rows < 1 || *request.rows > 1000))
		return reply(400, "invalid_field", "rows must be in 1..1000");
	if (request.cols && (*request.cols < 3 || *request.cols > 3600))
		return reply(400, "invalid_field", "cols must be in 3..3600");
	std::string id;
	{
		std::lock_guard lock(mutex_);
		if (stopping_)
			return reply(503, "stopping", "the station is shutting down");
		if (stationBusy(state_))
			return reply(409, "busy", std::string("the station is busy: ") + stationStateName(state_) +
							  (job_.is_object() ? " " + job_.value("id", std::string()) : ""));
		if (readingLabel_)
			return reply(409, "busy", "the station is reading a label");
		if (!hasCalibration_)
			return reply(503, "no_calibration",
				     "the station has no calibration: calibrate it first (POST /api/v1/calibration)");
		if (archive_ && config_.storage.freeArchived && store_.freeMb() < config_.storage.minFreeMb)
			archive_->freeArchived(config_.storage.minFreeMb);
		const int64_t freeMb = store_.freeMb();
		if (freeMb < config_.storage.minFreeMb)
			return reply(507, "disk_full", "only " + std::to_string(freeMb) + " MiB free on " +
							       config_.storage.stateDir.string() + ", at least " +
							       std::to_string(config_.storage.minFreeMb) + " MiB needed");
		id = store_.newScanId();
		if (id.empty())
			return reply(503, "busy", "no free scan id this second, try again");
		state_ = StationState::Homing;
		currentScan_ = id;
		cancel_ = false;
		const int views = request.views.value_or(config_.scan.views);
		job_ = {{"kind", "scan"}, {"id", id}, {"stage", "starting"}, {"view", 0}, {"views", views},
			{"percent", 0.0}, {"started", isoNow()}};
		ledFault_ = false;
	}
	ScanRequest withRecord = request;
	for (const auto &[field, value] : loadLastUsed(config_.storage.stateDir))
		if (!withRecord.record.count(field))
			withRecord.record[field] = value;
	if (Status st = saveLastUsed(config_.storage.stateDir, withRecord.record); !st.ok())
		log::category("station")->warn("cannot remember the last site, trench and operator: {}", st.message());
	/* The state's event before the job starts: a job that ends at once (a device that fails its
	 * first call) set its own end first, and this then left the station homing with no job. */
	setState(StationState::Homing, "homing");
	if (jobThread_.joinable())
		jobThread_.join(); // the previous job's thread, already finished
	jobThread_ = std::thread([this, id, withRecord] { runScan(id, withRecord); });
	if (jobStartedHook_)
		jobStartedHook_();
	StationReply r = reply(202);
	r.id = id;
	return r;
}

StationReply Station::cancel()
{
	std::string id;
	{
		std::lock_guard lock(mutex_);
		if (!stationBusy(state_) || !job_.is_object())
			return reply(404, "no_job", "no job is running");
		id = job_.value("id", std::string());
		cancel_ = true;
	}
	placementCv_.notify_all();
	/* Ends a running move at once; the session then blanks the projector and turns the motor off. */
	if (devices_->table)
		devices_->table->stop();
	log::category("station")->info("cancel requested for {}", id);
	StationReply r = reply(202);
	r.id = id;
	return r;
}

void Station::runScan(std::string id, ScanRequest request)
{
	const auto started = Clock::now();
	const std::string startedIso = isoNow();
	Devices &d = *devices_;
	std::unique_ptr<StagedScan> staged;
	if (Status st = store_.beginScan(id, staged); !st.ok()) {
		finishJob(st, "scan");
		return;
	}
	const int views = request.views.value_or(config_.scan.views);
	d.table->clearStop(); // a stop from an earlier job's cancel must not cancel this one's moves
	DeviceScanOptions o;
	o.folder = staged->path();
	o.scanId = id;
	o.session.views = views;
	o.session.cameraFormat = d.cameraFormat;
	o.session.decode.gamma = d.decodeGamma;
	o.session.crop.voxelMm = config_.scan.voxelMm;
	/* Exposure per relic and HDR ([camera] exposure, [scan] hdr); no exposure longer than a frame. */
	o.session.meterExposure = config_.scan.meterExposure;
	o.session.hdr.mode = config_.scan.meterExposure ? config_.scan.hdr : sl::HdrMode::Off;
	if (d.cameraFormat.fps > 0)
		o.session.exposureLimits.maxUs = std::min(o.session.exposureLimits.maxUs, 1e6 / d.cameraFormat.fps);
	if (d.plateRadiusMm > 0)
		o.session.crop.maxRadiusMm = std::min(o.session.crop.maxRadiusMm, d.plateRadiusMm);
	o.session.cancel = &cancel_;
	o.session.stage = [&](const char *stage, int view, int n) {
		const std::string s = stage;
		if (s == "homing")
			setState(StationState::Homing, s);
		else if (s == "capturing") {
			if (state() != StationState::Capturing)
				setState(StationState::Capturing, s);
			progress(s, view + 1, n, 80.0 * view / n);
		} else if (s == "reconstructing") {
			setState(StationState::Reconstructing, s);
			progress(s, n, n, 80.0);
		}
	};
	o.stage = [&](const char *stage) {
		const std::string s = stage;
		if (s == "merging") {
			setState(StationState::Merging, s);
			progress(s, views, views, 82.0);
		} else if (s == "unfolding") {
			setState(StationState::Unfolding, s);
			progress(s, views, views, 88.0);
		} else if (s == "saving") {
			setState(StationState::Saving, s);
			progress(s, views, views, 96.0);
		}
	};
	o.icp = config_.scan.icp;
	o.unfold = true;
	o.unfoldRows = request.rows.value_or(config_.unfold.rows);
	o.unfoldCols = request.cols.value_or(config_.unfold.cols);
	o.keepCalibration = true;
	o.started = started;
	sl::Calibration calibration;
	json calibInfo;
	{
		std::lock_guard lock(mutex_);
		calibration = d.calibration;
		calibInfo = calibrationInfo_;
	}
	o.manifest["id"] = id;
	o.manifest["started"] = startedIso;
	o.manifest["config"] = stationConfigJson(config_);
	o.manifest["calibration"] = calibInfo;
	o.manifest["calibration"]["file"] = "calibration.yml";
	o.manifest["calibration"]["source"] = "calibration/current.yml";
	o.manifest["software"] = {{"name", "relicscan"}, {"version", RELICSCAN_VERSION}};
	if (d.rig)
		o.manifest["scene"] = {{"name", d.scene.name},
				       {"file", config_.sim.scene.empty() ? "built-in" : config_.sim.scene.string()}};

	SimScanResult r = runDeviceScan({*d.table, *d.projector, *d.camera}, d.patterns, calibration, o);
	if (!r.status.ok()) {
		staged.reset(); // nothing of a failed scan stays
		finishJob(r.status, "scan");
		return;
	}
	json manifest = std::move(r.manifest);
	manifest.erase("scan_id");
	manifest["id"] = id;
	manifest["status"] = "complete";
	manifest["finished"] = isoNow();
	json written;
	const auto tCommit = Clock::now();
	Status recorded = writeNewRecord(staged->path(), request.record, startedIso);
	if (!recorded.ok()) {
		staged.reset();
		finishJob(recorded, "scan");
		return;
	}
	if (Status st = staged->commit(std::move(manifest), &written); !st.ok()) {
		staged.reset();
		finishJob(st, "scan");
		return;
	}
	staged.reset();
	/* After the last frame: the last view's reconstruction, merge, cloud.ply, unfold (in the
	 * manifest's timings_ms), then the store's sha256, fsyncs and rename (here). */
	log::category("station")->info("scan {} stored: {:.0f} ms after its last frame (commit {:.0f} ms), {:.1f} s in all",
				       id, std::chrono::duration<double, std::milli>(Clock::now() - r.lastFrame).count(),
				       std::chrono::duration<double, std::milli>(Clock::now() - tCommit).count(),
				       std::chrono::duration<double>(Clock::now() - started).count());
	const uint64_t points = written.contains("points") ? written["points"].value("final", uint64_t(0)) : 0;
	emit("scan_done", {{"id", id}, {"points", points}});
	if (archive_)
		archive_->wake();
	finishJob({}, "scan");
}

StationReply Station::startCalibration()
{
	{
		std::lock_guard lock(mutex_);
		if (stopping_)
			return reply(503, "stopping", "the station is shutting down");
		if (stationBusy(state_))
			return reply(409, "busy", std::string("the station is busy: ") + stationStateName(state_));
		if (readingLabel_)
			return reply(409, "busy", "the station is reading a label");
		state_ = StationState::Calibrating;
		cancel_ = false;
		waitingPlacement_ = false;
		job_ = {{"kind", "calibration"}, {"id", "calibration"}, {"stage", "starting"}, {"view", 0},
			{"views", 0}, {"percent", 0.0}, {"started", isoNow()}};
	}
	/* The state's event before the job starts (see startScan). */
	setState(StationState::Calibrating, "calibrating");
	if (jobThread_.joinable())
		jobThread_.join();
	jobThread_ = std::thread([this] { runCalibration(); });
	if (jobStartedHook_)
		jobStartedHook_();
	StationReply r = reply(202);
	r.id = "calibration";
	return r;
}

StationReply Station::continueCalibration()
{
	std::lock_guard lock(mutex_);
	if (state_ != StationState::Calibrating || !waitingPlacement_)
		return reply(409, "not_waiting", "no calibration is waiting for the board to be placed");
	waitingPlacement_ = false;
	placementCv_.notify_all();
	return reply(202);
}

/* ---- the calibration ------------------------------------------------------------------- */

/* What the calibration's stages share: the board's placements and the angles the table turns it
 * to, the capture's state on the devices, and what the job found. */
struct Station::CalibrationRun {
	std::vector<sim::BoardPlacement> placements = sim::defaultBoardPlacements();
	std::vector<double> anglesDeg = sim::SimCalibrationOptions().anglesDeg;
	int placementCount() const { return static_cast<int>(placements.size()); }

	/* The capture on the devices. */
	sl::BoardSpec board; // the station's printed board ([calibration] in the config)
	bool projectorOpen = false, cameraOpen = false;
	std::vector<sl::Image> images; // the pattern set with rows, rendered
	int white = -1, black = -1;    // its white and black frames
	sl::ExposureLimits limits;
	std::vector<sl::BoardObservation> observations;
	std::vector<sl::WhiteBalanceResult> balance; // from the board's white squares (RGB cameras)

	/* What it found. */
	sl::ProcamCalibrationResult result;
	int64_t latencyNs = 0; // the projector's (the virtual rig's has none)
	int64_t latencyLowerNs = 0, latencyJitterNs = 0;
	json exposures = json::array(); // the locked exposure of the latency and of each placement
};

/* The calibration job: the poses captured (or on the virtual rig rendered), solved, checked
 * against the bounds, stored as the current calibration and loaded; any failure ends the job
 * with its reason and the current calibration stays. */
void Station::runCalibration()
{
	auto log = log::category("station");
	Devices &d = *devices_;
	const auto t0 = Clock::now();
	d.table->clearStop();
	CalibrationRun run;
	Status st;
	if (d.rig && !rigByHand_)
		st = calibrateRig(run);
	else if (st = captureCalibration(run); st.ok())
		solveCalibration(run);
	if (!st.ok()) {
		finishJob(st, "calibration");
		return;
	}
	const sl::ProcamCalibrationResult &c = run.result;
	if (!c.status.ok()) {
		finishJob({c.status.code(), "calibration: " + c.status.message()}, "calibration");
		return;
	}
	json figures = calibrationFigures(c);
	figures["created"] = isoNow();
	figures["projector_latency_ns"] = run.latencyNs;
	/* its spread over the trials (files written before these keys read as before) */
	figures["projector_latency_lower_ns"] = run.latencyLowerNs;
	figures["projector_latency_jitter_ns"] = run.latencyJitterNs;
	if (!run.exposures.empty())
		figures["exposure"] = run.exposures; // the locked exposure of the latency and of each placement
	figures["time_ms"] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
	if (st = checkCalibrationBounds(c); !st.ok()) {
		finishJob(st, "calibration");
		return;
	}
	if (st = storeCalibration(run, figures); !st.ok()) {
		finishJob(st, "calibration");
		return;
	}
	log->info("calibrated: rms camera {:.3f} px, projector {:.3f} px, stereo {:.3f} px, axis {:.3f} mm",
		  c.calibration.rmsCamera, c.calibration.rmsProjector, c.calibration.rmsStereo, c.axisRmsMm);
	json info;
	{
		std::lock_guard lock(mutex_);
		info = calibrationInfo_;
		info["present"] = true;
	}
	emit("calibration_done", info);
	finishJob({}, "calibration");
}

/* The job's placement (0: before the first) and what the user is asked to do, for the page. */
void Station::placementProgress(int placement, int placements, const std::string &instruction, double percent)
{
	{
		std::lock_guard lock(mutex_);
		if (job_.is_object()) {
			job_["placement"] = placement;
			job_["placements"] = placements;
			job_["instruction"] = instruction;
		}
	}
	progress("calibrating", placement, placements, percent);
}

/* The virtual rig: the same placements and angles, rendered (no one to place the board). */
Status Station::calibrateRig(CalibrationRun &run)
{
	Devices &d = *devices_;
	const int nPlacements = run.placementCount();
	const int nAngles = static_cast<int>(run.anglesDeg.size());
	sim::SimCalibrationOptions so;
	so.cancel = &cancel_; // a cancel or SIGTERM stops it between poses (a pose is about a second)
	so.progress = [&](int done, int total) {
		const int p = std::min(nPlacements - 1, done / std::max(1, nAngles));
		placementProgress(p + 1, nPlacements, placementInstruction(run.placements, p),
				  95.0 * done / std::max(1, total));
	};
	run.result = sim::calibrateSim(d.world->rig(), so);
	if (cancel_ || isCancelled(run.result.status))
		return cancelledStatus("calibration");
	return {};
}

/* Real devices: for each placement the user stands the board and confirms (button press or
 * POST /calibration/continue); the table turns it to each angle; the full pattern set with rows
 * is shown and captured; each pose is decoded and observed. Whatever happens, the devices are
 * closed and the table disabled at the end. */
Status Station::captureCalibration(CalibrationRun &run)
{
	Devices &d = *devices_;
	{
		std::lock_guard lock(mutex_);
		run.board.cols = config_.calibration.boardCols;
		run.board.rows = config_.calibration.boardRows;
		run.board.squareMm = config_.calibration.squareMm;
		run.board.liftMm = config_.calibration.liftMm;
	}
	Status st = openCalibrationDevices(run);
	for (int i = 0; st.ok() && i < d.calibPatterns.frameCount(); ++i)
		run.images.push_back(d.calibPatterns.render(i));
	run.white = d.calibPatterns.indexOf(sl::FrameKind::White);
	run.black = d.calibPatterns.indexOf(sl::FrameKind::Black);
	if (d.cameraFormat.fps > 0)
		run.limits.maxUs = std::min(run.limits.maxUs, 1e6 / d.cameraFormat.fps);
	if (st.ok())
		st = meterCalibrationExposure(run, 0);
	if (st.ok())
		st = measureCalibrationLatency(run);
	for (int p = 0; st.ok() && p < run.placementCount(); ++p)
		st = captureCalibrationPlacement(run, p);
	closeCalibrationDevices(run);
	return st;
}

/* The table enabled and homed, the projector opened, the camera opened and started, in that
 * order: the first failure stops there (run says what is open, for closeCalibrationDevices). */
Status Station::openCalibrationDevices(CalibrationRun &run)
{
	Devices &d = *devices_;
	if (int e = d.table->enable(true); e < 0)
		return {StatusCode::IoError, "turntable: enable failed: " + drivers::errorName(e)};
	if (int e = d.table->home(); e < 0)
		return {StatusCode::IoError, "turntable: home failed: " + drivers::errorName(e)};
	if (int e = d.projector->open(); e < 0)
		return deviceFailure(*d.projector, "projector: open failed: ", e);
	run.projectorOpen = true;
	if (int e = d.camera->open(d.cameraFormat); e < 0)
		return deviceFailure(*d.camera, "camera: open failed: ", e);
	run.cameraOpen = true;
	if (int e = d.camera->start(); e < 0)
		return deviceFailure(*d.camera, "camera: start failed: ", e);
	return {};
}

/* The camera stopped and closed, the projector blanked and closed (those that were opened), the
 * table disabled. */
void Station::closeCalibrationDevices(const CalibrationRun &run)
{
	Devices &d = *devices_;
	if (run.cameraOpen) {
		(void)d.camera->stop();
		d.camera->close();
	}
	if (run.projectorOpen) {
		int64_t t = 0;
		(void)d.projector->blank(t);
		d.projector->close();
	}
	(void)d.table->enable(false);
}

/* One exposure for all of a pose's frames (issue 21): a camera on its own auto exposure moves it
 * between the patterns, and the projector's latency is measured at a fixed one. [camera] exposure
 * given: the camera has it from its config. Else metered as a scan meters its relic, on the whole
 * frame (the plate for the latency, placement 0, then the board of each placement): the white
 * frame's 99th percentile put under saturation, then locked. */
Status Station::meterCalibrationExposure(CalibrationRun &run, int placement)
{
	if (!config_.scan.meterExposure)
		return {};
	Devices &d = *devices_;
	const sl::ExposureLimits &limits = run.limits;
	sl::ExposureSetting e = sl::settingForScale(ScanSessionOptions().startExposureUs, limits);
	sl::MaskLevels levels;
	int frames = 0;
	for (int step = 0; step < 6; ++step) {
		drivers::CameraControls cc;
		cc.exposureUs = e.exposureUs;
		cc.analogueGain = e.gain;
		cc.autoExposure = false;
		if (int err = d.camera->setControls(cc); err < 0)
			return deviceFailure(*d.camera, "camera: set exposure failed: ", err);
		sl::Image w, b;
		if (Status s = showAndGrab(*d.projector, *d.camera, run.images[static_cast<size_t>(run.white)], w, nullptr);
		    !s.ok())
			return s;
		if (Status s = showAndGrab(*d.projector, *d.camera, run.images[static_cast<size_t>(run.black)], b, nullptr);
		    !s.ok())
			return s;
		frames += 2;
		levels = sl::measureMask(w, b, {}, limits.saturatedLevel, sl::HdrOptions().minModulation);
		const sl::MeterStep ms = sl::meterStep(e, levels, limits);
		if (ms.done)
			break;
		e = ms.next;
	}
	drivers::CameraControls cc;
	cc.exposureUs = e.exposureUs;
	cc.analogueGain = e.gain;
	cc.autoExposure = false;
	if (int err = d.camera->setControls(cc); err < 0)
		return deviceFailure(*d.camera, "camera: set exposure failed: ", err);
	run.exposures.push_back({{"placement", placement},
				 {"exposure_us", e.exposureUs},
				 {"gain", e.gain},
				 {"white_p99", levels.whiteP99},
				 {"saturated_fraction", levels.saturatedFraction},
				 {"frames", frames}});
	log::category("station")->info(
		"calibration: {} at exposure {:.0f} us, gain {:.2f} (white p99 {:.0f} DN, {:.2f} % saturated; {} frames)",
		placement == 0 ? std::string("the latency") : "placement " + std::to_string(placement), e.exposureUs,
		e.gain, levels.whiteP99, 100 * levels.saturatedFraction, frames);
	return {};
}

/* The projector's latency (scan-out and input lag), measured on the plate before the board is
 * placed, stored with the calibration and added to every show() from then on. */
Status Station::measureCalibrationLatency(CalibrationRun &run)
{
	Devices &d = *devices_;
	placementProgress(0, run.placementCount(), "measuring the projector's latency: keep the plate clear", 1.0);
	const drivers::ProjectorLatencyResult lat = drivers::measureProjectorLatency(*d.projector, *d.camera, {});
	Status st;
	if (lat.status < 0)
		st = {StatusCode::IoError, "projector: latency not measured: " + lat.message};
	else {
		run.latencyNs = lat.latencyNs;
		run.latencyLowerNs = lat.lowerNs;
		run.latencyJitterNs = lat.jitterNs;
	}
	d.projector->setLatencyNs(run.latencyNs);
	return st;
}

/* Waits for someone to stand the board and continue (the page shows the job waiting, so that
 * "board placed, continue" answers); a cancel or a shutdown ends the wait and the calibration. */
Status Station::waitForPlacement()
{
	{
		std::unique_lock lock(mutex_);
		waitingPlacement_ = true;
		if (job_.is_object())
			job_["waiting"] = true; // for the page: "board placed, continue" now answers
	}
	emit("state", status());
	{
		std::unique_lock lock(mutex_);
		placementCv_.wait(lock, [&] { return !waitingPlacement_ || cancel_ || stopping_; });
		waitingPlacement_ = false;
		if (job_.is_object())
			job_["waiting"] = false;
	}
	if (cancel_ || stopping_)
		return cancelledStatus("calibration");
	return {};
}

/* One placement of the board: the user asked to stand it and continue, the table turned to the
 * first angle, the exposure metered on the board and locked, then each angle's pose captured. */
Status Station::captureCalibrationPlacement(CalibrationRun &run, int placement)
{
	Devices &d = *devices_;
	const int nPlacements = run.placementCount();
	placementProgress(placement + 1, nPlacements,
			  placementInstruction(run.placements, placement) + ", then press the button or \"continue\"",
			  95.0 * placement / nPlacements);
	if (Status st = waitForPlacement(); !st.ok())
		return st;
	if (int e = d.table->rotateTo(run.anglesDeg.front() * M_PI / 180.0); e < 0)
		return rotateFailure(cancel_, e);
	if (Status st = meterCalibrationExposure(run, placement + 1); !st.ok())
		return st;
	for (const double angleDeg : run.anglesDeg)
		if (Status st = captureCalibrationPose(run, placement, angleDeg); !st.ok())
			return st;
	return {};
}

/* One pose: the table turned to the angle, every frame of the pattern set shown and grabbed (the
 * white and the black kept in colour too), decoded and the board observed in it, where the table
 * stands; its white squares give a white balance (RGB cameras). */
Status Station::captureCalibrationPose(CalibrationRun &run, int placement, double angleDeg)
{
	Devices &d = *devices_;
	if (int e = d.table->rotateTo(angleDeg * M_PI / 180.0); e < 0)
		return rotateFailure(cancel_, e);
	std::vector<sl::Image> frames(run.images.size());
	sl::Image whiteRgb, blackRgb;
	for (size_t i = 0; i < run.images.size(); ++i) {
		const int k = static_cast<int>(i);
		sl::Image *rgb = k == run.white ? &whiteRgb : k == run.black ? &blackRgb : nullptr;
		if (Status st = showAndGrab(*d.projector, *d.camera, run.images[i], frames[i], rgb); !st.ok())
			return st;
	}
	std::vector<const sl::Image *> ptrs;
	for (const auto &f : frames)
		ptrs.push_back(&f);
	sl::DecodeOptions dopt;
	dopt.gamma = d.decodeGamma;
	const sl::DecodeResult decoded = sl::decode(d.calibPatterns, ptrs, dopt);
	sl::BoardObservation ob = sl::observeBoard(frames[static_cast<size_t>(run.white)], decoded, run.board);
	ob.turntableRad = d.table->positionRad();
	ob.placement = placement;
	if (!ob.corners.empty() && !whiteRgb.empty() && !blackRgb.empty()) {
		sl::ReflectanceOptions ro;
		ro.gamma = d.decodeGamma;
		run.balance.push_back(sl::measureWhiteBalance(whiteRgb, blackRgb, ob.corners, run.board, ro));
	}
	run.observations.push_back(std::move(ob));
	return {};
}

/* The camera, the projector and the turntable's axis solved from the observations, with the
 * white balance of the board's white squares. */
void Station::solveCalibration(CalibrationRun &run)
{
	const Devices &d = *devices_;
	sl::ProcamCalibrationOptions po;
	po.estimateAxis = true;
	run.result = sl::calibrateProcam(run.observations, run.board, static_cast<int>(d.cameraFormat.width),
					 static_cast<int>(d.cameraFormat.height), d.calibPatterns.projectorWidth(),
					 d.calibPatterns.projectorHeight(), po);
	if (const sl::WhiteBalanceResult wb = sl::combineWhiteBalance(run.balance);
	    run.result.status.ok() && wb.status.ok())
		run.result.calibration.whiteBalance = wb.gain;
}

/* Written to .incoming, installed as the current calibration with its figures, and loaded. */
Status Station::storeCalibration(const CalibrationRun &run, const json &figures)
{
	const fs::path tmp = store_.stateDir() / ".incoming" / ("calibration-" + compactNow() + ".yml");
	Status st = sl::writeCalibration(tmp, run.result.calibration);
	if (st.ok())
		st = store_.installCalibration(tmp, figures);
	std::error_code ec;
	fs::remove(tmp, ec);
	if (st.ok())
		st = loadCalibration();
	return st;
}

/* ---- the button ------------------------------------------------------------------------ */

void Station::onButtonPress()
{
	auto log = log::category("station");
	bool acknowledge = false, waiting = false;
	StationState s;
	{
		std::lock_guard lock(mutex_);
		s = state_;
		waiting = waitingPlacement_;
		if (!stationBusy(s) && ledFault_) {
			ledFault_ = false; // the fault is seen: the LED goes back to steady
			acknowledge = true;
		}
	}
	if (acknowledge) {
		log->info("button: fault acknowledged");
		updateLed();
		return;
	}
	if (waiting) {
		(void)continueCalibration();
		return;
	}
	if (stationBusy(s)) {
		log->info("button: pressed while {}: hold it 2 s to cancel", stationStateName(s));
		return;
	}
	StationReply r = startScan({});
	if (r.httpStatus >= 400)
		log->warn("button: cannot start a scan: {}", r.detail);
	else
		log->info("button: scan {} started", r.id);
}

void Station::onButtonLongPress()
{
	if (stationBusy(state())) {
		(void)cancel();
		log::category("station")->info("button: long press, cancelling");
	}
}

void Station::buttonLoop()
{
	auto log = log::category("station");
	bool reported = false;
	while (!stopping_) {
		drivers::ButtonEvent ev;
		const int e = button_->waitEvent(200'000'000, ev);
		if (e == -ETIMEDOUT)
			continue;
		if (e < 0) {
			if (!reported)
				log->error("button: {}: {}", drivers::errorName(e), button_->lastError());
			reported = true;
			std::this_thread::sleep_for(std::chrono::milliseconds(500));
			continue;
		}
		reported = false;
		if (ev.type == drivers::ButtonEventType::LongPress)
			onButtonLongPress();
		else
			onButtonPress();
	}
}

/* ---- stored scans ---------------------------------------------------------------------- */

StationReply Station::deleteScan(const std::string &id)
{
	if (!isValidScanId(id))
		return reply(404, "not_found", "no scan " + id);
	if (currentScanId() == id)
		return reply(409, "being_written", "scan " + id + " is being written");
	{
		std::lock_guard lock(cache_->mutex);
		cache_->entries.remove_if([&](const UnfolderCache::Entry &e) { return e.id == id; });
	}
	Status st = store_.remove(id);
	if (st.code() == StatusCode::NotFound)
		return reply(404, "not_found", "no scan " + id);
	if (!st.ok())
		return reply(500, "storage", st.message());
	StationReply r = reply(200);
	r.body = {{"deleted", id}};
	return r;
}

namespace {

struct RenderSetup {
	StationReply reply;
	unfold::UnfoldOptions options;
};

constexpr int64_t kMaxRenderCells = 200 * 360;

RenderSetup renderOptions(const RenderRequest &q, int defaultRows, int defaultCols)
{
	RenderSetup s;
	unfold::UnfoldOptions &o = s.options;
	o.axis.mode = unfold::AxisMode::GivenZ; // a station scan is in the turntable frame
	o.rows = q.rows.value_or(defaultRows);
	o.cols = q.cols.value_or(defaultCols);
	/* The grid's size bounds a render's time, memory and files (1000 x 3600 wrote 605 MB and took
	 * 2.7 GB): at most the page's largest, 200 x 360. */
	if (int64_t(o.rows) * o.cols > kMaxRenderCells) {
		s.reply = reply(400, "invalid_field",
				"rows x cols is at most " + std::to_string(kMaxRenderCells) + " (200 x 360), got " +
					std::to_string(o.rows) + " x " + std::to_string(o.cols));
		return s;
	}
	o.rotateDeg = q.rotateDeg.value_or(0.0);
	o.filterLo = q.filterLo.value_or(0.0);
	o.filterHi = q.filterHi.value_or(1.0);
	if (const auto m = unfold::methodFromName(q.method))
		o.method = *m;
	else
		s.reply = reply(400, "invalid_field", "method must be paper, cylinder or cone");
	if (const auto g = unfold::guideModeFromName(q.guide))
		o.guide = *g;
	else
		s.reply = reply(400, "invalid_field", "guide must be axis, centerline or meridian");
	if (const auto sp = unfold::splitModeFromName(q.split))
		o.split = *sp;
	else
		s.reply = reply(400, "invalid_field", "split must be guide, meridian or auto");
	if (q.face != "exterior" && q.face != "interior")
		s.reply = reply(400, "invalid_field", "face must be exterior or interior");
	if (s.reply.httpStatus < 400)
		if (Status st = unfold::validateOptions(o); !st.ok())
			s.reply = reply(400, "invalid_field", st.message());
	return s;
}

/* face=interior needs a sherd's interior development: 400 for a whole vessel's scan (it has no
 * interior face to develop), 422 for a sherd whose interior face was too small to develop. */
StationReply interiorFace(const std::string &id, const unfold::UnfoldResult &result)
{
	if (!result.axis.fragment)
		return reply(400, "invalid_field", "face=interior is for a sherd's scan: scan " + id + " is a whole vessel's");
	if (!result.interior)
		return reply(422, "unfold", "scan " + id + ": the sherd's interior face is not developed (fewer than 100 "
							    "interior points, or its faces are not told apart)");
	return reply(200);
}

} // namespace

/* The scan's Unfolder from the cache (LRU of the last scans looked at), made from cloud.ply on a
 * miss; rows and cols are the scan's own grid. */
StationReply Station::cachedUnfolder(const std::string &id, CachedUnfolder &entry)
{
	{
		std::lock_guard lock(cache_->mutex);
		for (auto it = cache_->entries.begin(); it != cache_->entries.end(); ++it)
			if (it->id == id) {
				cache_->entries.splice(cache_->entries.begin(), cache_->entries, it);
				entry = cache_->entries.front();
				return reply(200);
			}
	}
	StoredFile f = store_.file(id, "cloud.ply");
	if (!f.status.ok())
		return reply(404, "not_found", "scan " + id + " has no cloud.ply");
	cloud::ReadCloudResult rr = cloud::readCloud(f.path);
	if (!rr.status.ok())
		return reply(500, "storage", "cloud.ply of " + id + ": " + rr.status.message());
	entry.id = id;
	entry.unfolder = std::make_shared<unfold::Unfolder>();
	entry.unfolder->setCloud(std::move(rr.cloud));
	entry.lock = std::make_shared<std::mutex>();
	json m;
	if (store_.readManifest(id, m).ok() && m.contains("unfold") && m["unfold"].is_object()) {
		entry.rows = m["unfold"].value("rows", config_.unfold.rows);
		entry.cols = m["unfold"].value("cols", config_.unfold.cols);
		entry.ownAxis = m["unfold"].value("axis", "z") == "auto";
	} else {
		entry.rows = config_.unfold.rows;
		entry.cols = config_.unfold.cols;
	}
	std::lock_guard lock(cache_->mutex);
	cache_->entries.push_front(entry);
	while (cache_->entries.size() > cache_->capacity)
		cache_->entries.pop_back();
	return reply(200);
}

PreviewReply Station::preview(const std::string &id, const RenderRequest &request)
{
	PreviewReply out;
	if (!isValidScanId(id) || !store_.exists(id)) {
		out.reply = reply(404, "not_found", "no scan " + id);
		return out;
	}
	if (request.widthPx < 64 || request.widthPx > 4096) {
		out.reply = reply(400, "invalid_field", "width must be in 64..4096");
		return out;
	}
	const std::string &image = request.image;
	if (image != "unfolded" && image != "relief" && image != "sections" && image != "distortion") {
		out.reply = reply(400, "invalid_field", "image must be unfolded, relief, sections or distortion");
		return out;
	}

	UnfolderCache::Entry entry;
	if (StationReply r = cachedUnfolder(id, entry); r.httpStatus >= 400) {
		out.reply = r;
		return out;
	}
	RenderSetup setup = renderOptions(request, entry.rows, entry.cols);
	if (setup.reply.httpStatus >= 400) {
		out.reply = setup.reply;
		return out;
	}
	if (entry.ownAxis)
		setup.options.axis.mode = unfold::AxisMode::Auto; // as the scan job unfolded the sherd
	std::lock_guard runLock(*entry.lock);
	const unfold::UnfoldResult result = entry.unfolder->run(setup.options);
	if (!result.status.ok()) {
		out.reply = reply(422, "unfold", result.status.message());
		return out;
	}
	const bool interior = request.face == "interior";
	if (interior) {
		if (StationReply r = interiorFace(id, result); r.httpStatus >= 400) {
			out.reply = r;
			return out;
		}
		if (image == "sections" || image == "distortion") {
			out.reply = reply(400, "invalid_field", "face=interior has the images unfolded and relief only");
			return out;
		}
	}
	/* The interior's development is rendered from its points alone (as fragment_outputs does). */
	cloud::PointCloud inner;
	if (interior) {
		const cloud::PointCloud &all = entry.unfolder->cloud();
		inner.points.reserve(result.interiorIndex.size());
		for (uint32_t i : result.interiorIndex) {
			inner.points.push_back(all.points[i]);
			if (all.hasColors())
				inner.colors.push_back(all.colors[i]);
		}
	}
	unfold::RasterOptions ro;
	ro.targetWidthPx = request.widthPx;
	ro.relief = image == "relief";
	ro.relief16 = false;
	ro.sections = image == "sections";
	ro.distortion = image == "distortion";
	ro.base = false; // the dial's image only
	const unfold::RasterResult raster = interior ? unfold::renderImages(inner, *result.interior, ro)
						     : unfold::renderImages(entry.unfolder->cloud(), result, ro);
	if (!raster.status.ok()) {
		out.reply = reply(500, "render", raster.status.message());
		return out;
	}
	const unfold::Image &img = image == "relief"	   ? raster.relief
				   : image == "sections"   ? raster.sections
				   : image == "distortion" ? raster.distortion
							   : raster.unfolded;
	out.png = unfold::encodePng(img, raster.dpi);
	out.mmPerPx = raster.mmPerPx;
	out.widthMm = raster.width * raster.mmPerPx;
	out.heightMm = raster.height * raster.mmPerPx;
	out.reply = reply(200);
	return out;
}

StationReply Station::saveRender(const std::string &id, const RenderRequest &request)
{
	if (!isValidScanId(id) || !store_.exists(id))
		return reply(404, "not_found", "no scan " + id);
	/* The dial's Unfolder: a render saved after turning it redoes only what changed. */
	UnfolderCache::Entry entry;
	if (StationReply r = cachedUnfolder(id, entry); r.httpStatus >= 400)
		return r;
	RenderSetup setup = renderOptions(request, entry.rows, entry.cols);
	if (setup.reply.httpStatus >= 400)
		return setup.reply;
	if (entry.ownAxis)
		setup.options.axis.mode = unfold::AxisMode::Auto; // as the scan job unfolded the sherd
	/* Room on the disk: old renders go first (they can be made again), never scans. */
	const int64_t minFree = config_.storage.minFreeMb;
	for (auto old = store_.renders(); store_.freeMb() < minFree && !old.empty(); old.erase(old.begin()))
		(void)store_.removeRender(old.front().scanId, old.front().renderId);
	if (const int64_t freeMb = store_.freeMb(); freeMb < minFree)
		return reply(507, "disk_full", "only " + std::to_string(freeMb) + " MiB free, " + std::to_string(minFree) +
						       " MiB needed ([storage] min_free_mb)");
	std::lock_guard runLock(*entry.lock);
	const cloud::PointCloud &cloud = entry.unfolder->cloud();
	const unfold::UnfoldResult result = entry.unfolder->run(setup.options);
	if (!result.status.ok())
		return reply(422, "unfold", result.status.message());
	const bool interior = request.face == "interior";
	if (interior)
		if (StationReply r = interiorFace(id, result); r.httpStatus >= 400)
			return r;
	std::unique_ptr<StagedScan> staged;
	if (Status st = store_.beginRender(id, staged); !st.ok())
		return reply(500, "storage", st.message());
	unfold::OutputContext ctx;
	ctx.input = "cloud.ply";
	ctx.pointsIn = cloud.size();
	json summary;
	if (Status st = unfold::writeUnfoldOutputs(staged->path(), cloud, setup.options, result, {}, ctx, &summary);
	    !st.ok())
		return reply(500, "storage", st.message());
	const std::string rid = staged->id();
	json manifest = {{"id", rid},
			 {"scan", id},
			 {"status", "complete"},
			 {"created", isoNow()},
			 {"options",
			  {{"rows", setup.options.rows},
			   {"cols", setup.options.cols},
			   {"rotate_deg", setup.options.rotateDeg},
			   {"filter", {setup.options.filterLo, setup.options.filterHi}},
			   {"method", request.method},
			   {"guide", request.guide},
			   {"split", request.split},
			   {"face", request.face}}},
			 {"software", {{"name", "relicscan"}, {"version", RELICSCAN_VERSION}}}};
	json written;
	if (Status st = staged->commit(manifest, &written); !st.ok())
		return reply(500, "storage", st.message());
	/* The quota of saved renders (all scans) and min_free_mb after this one: the oldest others go. */
	{
		auto all = store_.renders();
		uint64_t total = 0;
		for (const auto &u : all)
			total += u.bytes;
		const uint64_t quota = uint64_t(config_.storage.renderQuotaMb) << 20;
		for (const auto &u : all) {
			if (total <= quota && store_.freeMb() >= minFree)
				break;
			if (u.renderId == rid)
				continue;
			if (store_.removeRender(u.scanId, u.renderId).ok())
				total -= u.bytes;
		}
	}
	StationReply r = reply(201);
	r.id = rid;
	json files = json::object();
	if (written.contains("files"))
		for (auto &[name, info] : written["files"].items())
			files[name] = "/api/v1/scans/" + id + "/renders/" + rid + "/files/" + name;
	/* image: the face's development (face=interior: interior_unfolded.png). */
	const std::string image = interior ? "interior_unfolded.png" : "unfolded.png";
	r.body = {{"id", rid}, {"face", request.face}, {"files", files},
		  {"image", files.contains(image) ? files[image] : json(nullptr)}};
	return r;
}

Status Station::reload(const StationConfig &next)
{
	std::lock_guard lock(mutex_);
	const StationConfig &cur = config_;
	auto differs = [](const json &a, const json &b) { return a != b; };
	const json ca = stationConfigJson(cur), cb = stationConfigJson(next);
	for (const char *section :
	     {"http", "drivers", "sim", "turntable", "camera", "projector", "button", "led", "station", "archive"})
		if (ca.contains(section) && cb.contains(section) && differs(ca[section], cb[section]))
			return {StatusCode::InvalidArgument,
				std::string("[") + section + "] changed: that needs a restart (systemctl restart relicscan)"};
	if (cur.storage.stateDir != next.storage.stateDir)
		return {StatusCode::InvalidArgument, "[storage] state_dir changed: that needs a restart"};
	if (cur.storage.freeArchived != next.storage.freeArchived)
		return {StatusCode::InvalidArgument, "[storage] free_archived changed: that needs a restart"};
	config_.scan = next.scan;
	config_.unfold = next.unfold;
	config_.calibration = next.calibration; // read when a calibration starts
	config_.storage.minFreeMb = next.storage.minFreeMb;
	config_.storage.renderQuotaMb = next.storage.renderQuotaMb;
	config_.source = next.source;
	return {};
}

/* ---- the find's record ------------------------------------------------------------------- */

StationReply Station::editRecord(const std::string &id, const FindRecord &changes, const std::string &by)
{
	{
		std::lock_guard lock(mutex_);
		if (currentScan_ == id && stationBusy(state_))
			return reply(409, "busy", "scan " + id + " is being written: edit its record when it is stored");
	}
	if (!store_.exists(id))
		return reply(404, "not_found", "no scan " + id);
	RecordFile file;
	if (Status st = station::editRecord(store_.scanDir(id), changes, by, isoNow(), file); !st.ok())
		return reply(st.code() == StatusCode::BadInput ? 400 : 500, st.code() == StatusCode::BadInput ? "invalid_field" : "storage",
			     st.message());
	/* The last site, trench and operator stay the last scan's: an old scan's edit does not change them. */
	emit("record", {{"id", id}, {"record", recordJson(file.record)}, {"edits", file.log.size()}});
	if (archive_)
		archive_->recordChanged(id);
	StationReply r = reply(200);
	r.id = id;
	r.body = recordFileJson(file);
	r.body["id"] = id;
	return r;
}

FindRecord Station::lastUsedRecord() const
{
	return loadLastUsed(config_.storage.stateDir);
}

StationReply Station::readLabel()
{
	{
		std::lock_guard lock(mutex_);
		if (stopping_)
			return reply(503, "stopping", "the station is shutting down");
		if (stationBusy(state_) || readingLabel_)
			return reply(409, "busy", std::string("the station is busy: ") +
							  (readingLabel_ ? "reading a label" : stationStateName(state_)));
		if (!devices_->camera || !devices_->projector)
			return reply(503, "no_camera", "the station has no camera");
		readingLabel_ = true;
	}
	Devices &d = *devices_;
	Status st;
	bool projOpen = false, camOpen = false;
	sl::Image grey;
	if (int e = d.projector->open(); e < 0)
		st = deviceFailure(*d.projector, "projector: open failed: ", e);
	else
		projOpen = true;
	if (st.ok()) {
		if (int e = d.camera->open(d.cameraFormat); e < 0)
			st = deviceFailure(*d.camera, "camera: open failed: ", e);
		else if (camOpen = true; (e = d.camera->start()) < 0)
			st = deviceFailure(*d.camera, "camera: start failed: ", e);
	}
	if (st.ok()) {
		/* The projector's white lights the label. */
		const sl::Image white = d.patterns.render(d.patterns.indexOf(sl::FrameKind::White));
		st = showAndGrab(*d.projector, *d.camera, white, grey, nullptr);
	}
	if (camOpen) {
		(void)d.camera->stop();
		d.camera->close();
	}
	if (projOpen) {
		int64_t t = 0;
		(void)d.projector->blank(t);
		d.projector->close();
	}
	{
		std::lock_guard lock(mutex_);
		readingLabel_ = false;
	}
	if (!st.ok())
		return reply(500, "device", st.message());
	const LabelRead label = readLabelFromImage(grey);
	if (!label.status.ok())
		return reply(label.status.code() == StatusCode::NotFound ? 404 : 422,
			     label.status.code() == StatusCode::NotFound ? "no_label" : "not_a_label", label.status.message());
	StationReply r = reply(200);
	r.body = {{"record", label.fields}, {"text", label.text}};
	return r;
}

} // namespace relicscan::station

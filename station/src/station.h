#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "find_record.h"
#include "relicscan/common/status.h"
#include "scan_store.h"
#include "station_config.h"

namespace relicscan::drivers {
class Turntable;
class Camera;
class Projector;
class Button;
class StatusLed;
} // namespace relicscan::drivers

namespace relicscan::station {

class ArchiveSync;

/* Where the station is. Done, Failed and Cancelled are the idle station after a job that ended
 * so (a new job may start from them). */
enum class StationState {
	Idle,
	Homing,
	Capturing,
	Reconstructing,
	Merging,
	Unfolding,
	Saving,
	Calibrating,
	Done,
	Failed,
	Cancelled,
};
const char *stationStateName(StationState state);
/* A job runs (not idle, done, failed or cancelled). */
bool stationBusy(StationState state);

/* What a request to the station gets: an HTTP-like status and either an id or an error. */
struct StationReply {
	int httpStatus = 200;
	std::string id;
	std::string error, detail; // set when httpStatus >= 400
	nlohmann::json body;       // extra answer fields
};

struct ScanRequest {
	std::optional<int> views, rows, cols;
	FindRecord record; // the find's record (site, trench, operator default to the last used)
};

/* A re-render of a stored scan for the dial (preview) or to keep (saved render). */
struct RenderRequest {
	std::optional<int> rows, cols;
	std::optional<double> rotateDeg, filterLo, filterHi;
	std::string method = "paper"; // paper | cylinder | cone
	std::string guide = "axis";   // axis | centerline
	std::string split = "auto";   // guide | meridian | auto
	std::string image = "unfolded"; // preview only: unfolded | relief | sections | distortion
	/* A sherd's scan: which face's development (exterior | interior); a whole vessel has only its
	 * exterior (interior is refused with 400). */
	std::string face = "exterior";
	int widthPx = 1024;             // preview only
};
struct PreviewReply {
	StationReply reply;
	std::vector<uint8_t> png;
	double mmPerPx = 0.0, widthMm = 0.0, heightMm = 0.0;
};

/*
 * The station: owns the devices, the storage and the one job that runs at a time (a scan or a
 * calibration) as a state machine; the HTTP API, the button and systemd talk to it. Thread-safe:
 * every public call may come from any thread.
 */
class Station
{
public:
	explicit Station(StationConfig config);
	~Station();
	Station(const Station &) = delete;
	Station &operator=(const Station &) = delete;

	/* Button and LED given by the caller instead of the config's (before start(); tests drive a
	 * mock button and read a mock LED this way). Not owned: they must outlive the station. */
	void useButtonAndLed(drivers::Button *button, drivers::StatusLed *led);

	/* Tests (before start()): called by startScan and startCalibration once the job's thread
	 * runs, before they return. A test that waits in it for the job to end checks that a job
	 * ending at once is not overwritten by the start's own state, on every run, not by chance. */
	void setJobStartedHookForTest(std::function<void()> hook) { jobStartedHook_ = std::move(hook); }

	/* The virtual rig's calibration as on the station's own devices (before start()): it waits at
	 * each placement for someone to stand the board (a test, through sim::SimWorld::setSubject)
	 * and continue, and solves from what the devices captured, instead of rendering the poses
	 * itself. */
	void calibrateRigByHand(bool byHand);

	/* Opens the storage (removing a crash's leftovers), creates the devices, loads the current
	 * calibration, starts the button thread; on the virtual rig without a calibration, starts
	 * the calibration job. A device that cannot be created fails the start with its reason. */
	Status start();
	/* Cancels a running job (the table stops, the projector blanks), joins every thread. */
	void shutdown();

	StationReply startScan(const ScanRequest &request);
	StationReply startCalibration();
	StationReply continueCalibration();
	StationReply cancel();

	nlohmann::json status() const;
	StationState state() const;
	/* One line for systemd's STATUS=. */
	std::string statusLine() const;

	/* The scan being written by the running job ("" when none). */
	std::string currentScanId() const;

	StationReply deleteScan(const std::string &id);
	/* The find's record (find_record.h): edits a stored scan's, logging each change (by: who). */
	StationReply editRecord(const std::string &id, const FindRecord &changes, const std::string &by);
	/* The last site, trench and operator (of the last scan started with them): what a scan started
	 * without them gets. */
	FindRecord lastUsedRecord() const;
	/* Reads the find's label held up to the camera: one frame under the projector's white, its QR
	 * code decoded (body: {"record": fields, "text"}). 409 while a job runs, 404 when no code is
	 * in the frame, 422 when the code is not a find label. */
	StationReply readLabel();
	PreviewReply preview(const std::string &id, const RenderRequest &request);
	StationReply saveRender(const std::string &id, const RenderRequest &request);

	ScanStore &store() { return store_; }
	/* The archive's queue ([archive] enabled), else null. */
	ArchiveSync *archive() { return archive_.get(); }
	const StationConfig &config() const;
	/* SIGHUP: takes the parts of a new config that can change while running ([scan], [unfold],
	 * [storage] min_free_mb); refuses one whose devices, state dir or http differ (those need a
	 * restart) with the reason, keeping the old. */
	Status reload(const StationConfig &config);

	/* Events for /events: state, progress, scan_done, calibration_done, error. */
	using Listener = std::function<void(const std::string &event, const nlohmann::json &data)>;
	int subscribe(Listener listener);
	void unsubscribe(int token);

	/* The button's events (also what the button thread calls). */
	void onButtonPress();
	void onButtonLongPress();

private:
	struct Devices;
	struct Job;
	struct CachedUnfolder;
	struct UnfolderCache;

	void setState(StationState state, const std::string &stage = {});
	void emit(const std::string &event, const nlohmann::json &data);
	void progress(const std::string &stage, int view, int views, double percent);
	nlohmann::json statusLocked() const;
	void updateLed();
	void finishJob(const Status &status, const std::string &kind);
	void runScan(std::string id, ScanRequest request);

	/* The calibration job and its stages (station.cpp), sharing a CalibrationRun. */
	struct CalibrationRun;
	void runCalibration();
	void placementProgress(int placement, int placements, const std::string &instruction, double percent);
	Status calibrateRig(CalibrationRun &run);
	Status captureCalibration(CalibrationRun &run);
	Status openCalibrationDevices(CalibrationRun &run);
	void closeCalibrationDevices(const CalibrationRun &run);
	Status meterCalibrationExposure(CalibrationRun &run, int placement);
	Status measureCalibrationLatency(CalibrationRun &run);
	Status waitForPlacement();
	Status captureCalibrationPlacement(CalibrationRun &run, int placement);
	Status captureCalibrationPose(CalibrationRun &run, int placement, double angleDeg);
	void solveCalibration(CalibrationRun &run);
	Status storeCalibration(const CalibrationRun &run, const nlohmann::json &figures);

	Status makePatternSets(); // start(): a scan's and the calibration's pattern sets
	Status loadCalibration();
	void buttonLoop();
	StationReply cachedUnfolder(const std::string &id, CachedUnfolder &entry);

	mutable std::mutex mutex_;
	std::mutex ledMutex_; // the LED is set from the job, the button and the API threads
	StationConfig config_;
	ScanStore store_;
	std::unique_ptr<Devices> devices_;
	std::unique_ptr<UnfolderCache> cache_;
	std::unique_ptr<ArchiveSync> archive_;
	drivers::Button *button_ = nullptr; // the config's or the caller's
	drivers::StatusLed *led_ = nullptr;

	StationState state_ = StationState::Idle;
	nlohmann::json job_;       // null when idle
	nlohmann::json lastError_; // null or {error, detail, at}
	nlohmann::json calibrationInfo_;
	bool hasCalibration_ = false;
	bool rigByHand_ = false;
	bool ledFault_ = false;    // fast blink until the next press
	bool readingLabel_ = false; // readLabel() has the camera and projector
	std::string currentScan_;

	std::thread jobThread_, buttonThread_;
	std::function<void()> jobStartedHook_; // setJobStartedHookForTest
	std::atomic<bool> cancel_{false};
	std::atomic<bool> stopping_{false};
	bool waitingPlacement_ = false;
	std::condition_variable placementCv_;

	std::mutex listenersMutex_;
	std::map<int, Listener> listeners_;
	int nextListener_ = 1;
};

} // namespace relicscan::station

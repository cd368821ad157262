#include "scan_job.h"

#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <memory>

#include <sys/resource.h>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/log.h"
#include "relicscan/drivers/factory.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sim_calibration.h"
#include "relicscan/sim/sim_devices.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/merge_views.h"
#include "relicscan/sl/triangulate.h"
#include "relicscan/unfold/axis_estimation.h"
#include "relicscan/unfold/unfold_outputs.h"

namespace relicscan::station {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

std::string utcStamp()
{
	const std::time_t now = std::time(nullptr);
	std::tm tm{};
	gmtime_r(&now, &tm);
	char buf[32];
	std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", &tm);
	return buf;
}

struct LoadedScene {
	Status status;
	sim::SceneConfig scene;
};

LoadedScene loadSceneOrDefault(const fs::path &path)
{
	if (path.empty())
		return {{}, sim::defaultScene()};
	if (!fs::exists(path))
		return {{StatusCode::NotFound, "scene file " + path.string() + " does not exist"}, {}};
	sim::SceneResult r = sim::loadScene(path);
	return {r.status, std::move(r.scene)};
}

nlohmann::json calibrationJson(const sl::Calibration &c)
{
	return {{"camera", {{"fx", c.camera.fx}, {"fy", c.camera.fy}, {"cx", c.camera.cx}, {"cy", c.camera.cy}}},
		{"projector", {{"fx", c.projector.fx}, {"fy", c.projector.fy}, {"cx", c.projector.cx}, {"cy", c.projector.cy}}},
		{"rms_camera", c.rmsCamera},
		{"rms_projector", c.rmsProjector},
		{"rms_stereo", c.rmsStereo},
		{"turntable_axis_point", {c.axisPoint.x(), c.axisPoint.y(), c.axisPoint.z()}},
		{"turntable_axis_direction", {c.axisDirection.x(), c.axisDirection.y(), c.axisDirection.z()}},
		{"white_balance", {c.whiteBalance.x(), c.whiteBalance.y(), c.whiteBalance.z()}}};
}

nlohmann::json exposureJson(const ExposureReport &e, sl::HdrMode mode)
{
	nlohmann::json brackets = nlohmann::json::array();
	for (const sl::ExposureSetting &b : e.brackets.exposures)
		brackets.push_back({{"exposure_us", b.exposureUs}, {"gain", b.gain}});
	nlohmann::json j = {{"exposure_us", e.base.exposureUs},
			    {"gain", e.base.gain},
			    {"locked", true},
			    {"metered", e.metered},
			    {"mask_pixels", e.levels.pixels},
			    {"white_p99", e.levels.whiteP99},
			    {"dark_fraction", e.levels.lowModulationFraction},
			    {"saturated_fraction", e.levels.saturatedFraction},
			    {"metering_frames", e.meteringFrames},
			    {"metering_ms", e.meteringMs},
			    {"hdr", sl::hdrModeName(mode)},
			    {"hdr_reason", e.brackets.reason},
			    {"brackets", brackets},
			    {"base_bracket", e.brackets.base}};
	if (e.readBack.exposureUs)
		j["read_back"] = {{"exposure_us", *e.readBack.exposureUs},
				  {"gain", e.readBack.analogueGain.value_or(0.0)},
				  {"auto_exposure", e.readBack.autoExposure.value_or(false)}};
	return j;
}

/* A sherd on the turntable: the merged cloud is a fragment whose own axis (estimated from its
 * normals and profile, as `relicscan unfold --axis auto` does) is not the turntable's: leant
 * more than 1 deg from it, or more than 2 mm from it at the fragment's middle (and more than 3 of
 * the estimate's sd either way). A whole vessel, a partial scan of one (its fragment axis is the
 * turntable's) and a cloud whose axis is not found are unfolded about the turntable's axis, as
 * before. */
struct SherdCheck {
	bool sherd = false;
	unfold::AxisResult axis;
	double offDeg = 0.0, offMm = 0.0; // of the fragment's axis from the turntable's
	double ms = 0.0;
};

SherdCheck checkSherd(const cloud::PointCloud &cloud)
{
	SherdCheck c;
	const auto t0 = Clock::now();
	unfold::AxisOptions ao;
	ao.mode = unfold::AxisMode::Auto;
	c.axis = unfold::estimateAxis(cloud.points, ao, cloud.normals);
	c.ms = msSince(t0);
	if (!c.axis.status.ok() || !c.axis.fragment || cloud.points.empty())
		return c;
	const Eigen::Vector3d d = c.axis.direction.normalized();
	c.offDeg = std::acos(std::min(1.0, std::fabs(d.z()))) * 180.0 / M_PI;
	/* The fragment's middle: its points' mean; the fragment's axis point level with it. */
	Eigen::Vector3d mid = Eigen::Vector3d::Zero();
	for (const Eigen::Vector3f &p : cloud.points)
		mid += p.cast<double>();
	mid /= static_cast<double>(cloud.points.size());
	const Eigen::Vector3d w = mid - c.axis.origin;
	const Eigen::Vector3d onAxis = c.axis.origin + w.dot(d) * d;
	c.offMm = std::hypot(onAxis.x(), onAxis.y());
	c.sherd = (c.offDeg > std::max(1.0, 3.0 * c.axis.sdDeg)) || (c.offMm > std::max(2.0, 3.0 * c.axis.sdMm));
	return c;
}

long peakRssKiB()
{
	rusage u{};
	getrusage(RUSAGE_SELF, &u);
	return u.ru_maxrss;
}

/* One runDeviceScan(): its stages in the order they run, and what they share (the output folder,
 * the timings, the session's result, the merged cloud, the files written). Each stage returns
 * its failure; a staging folder opened here is removed when the run goes out of scope
 * uncommitted. */
class DeviceScan
{
public:
	DeviceScan(const ScanDevices &devices, const sl::PatternSet &patterns, const sl::Calibration &calibration,
		   const DeviceScanOptions &options, StagedDir *staged, SimScanResult &r)
		: devices_(devices), patterns_(patterns), calibration_(calibration), options_(options), r_(r),
		  staged_(staged), intoFolder_(!staged && !options.folder.empty()),
		  outFolder_(intoFolder_ ? options.folder : fs::path()), mopt_(mergeOptions(options)),
		  merger_(mopt_.voxelMm)
	{
	}

	Status openOutput();
	Status capture();
	Status merge();
	Status writeCloud();
	Status unfoldCloud();
	void fillManifest();
	Status publish();

private:
	/* Without ICP (which needs the views apart) each view is folded into the merge's voxel grid
	 * as it is reconstructed. */
	static sl::MergeOptions mergeOptions(const DeviceScanOptions &options)
	{
		sl::MergeOptions mopt = options.session.crop;
		mopt.icp = options.icp;
		return mopt;
	}
	bool cancelled() const { return options_.session.cancel && options_.session.cancel->load(); }
	fs::path file(const char *name) const { return intoFolder_ ? options_.folder / name : staged_->file(name); }
	void sessionTimings();
	nlohmann::json unfoldManifest() const;

	const ScanDevices &devices_;
	const sl::PatternSet &patterns_;
	const sl::Calibration &calibration_;
	const DeviceScanOptions &options_;
	SimScanResult &r_;
	StagedDir own_;
	StagedDir *staged_;
	const bool intoFolder_;
	const fs::path outFolder_;
	nlohmann::json timings_ = nlohmann::json::object();
	const sl::MergeOptions mopt_;
	sl::VoxelMerger merger_;
	ScanSessionResult session_;
	nlohmann::json viewInfo_ = nlohmann::json::array();
	std::vector<cloud::PointCloud> views_;
	sl::MergeResult merged_;
	nlohmann::json files_;
	nlohmann::json unfoldSummary_;
	SherdCheck sherdCheck_;
};

/* The folder written into: the caller's staging folder, options.folder as it is, or a staging
 * folder opened here for outDir/scanId; the timings the caller measured before. */
Status DeviceScan::openOutput()
{
	if (!staged_ && !intoFolder_) {
		if (options_.scanId.empty())
			return {StatusCode::InvalidArgument, "scan: no scan id"};
		if (Status st = own_.open(options_.outDir / options_.scanId); !st.ok())
			return st;
		staged_ = &own_;
	}
	if (options_.manifest.is_object() && options_.manifest.contains("timings_ms"))
		timings_ = options_.manifest["timings_ms"];
	return {};
}

/* Capture and reconstruct each view, the next view's capture overlapping this one's decoding;
 * the views' figures kept for the manifest, their clouds (ICP) for the merge. */
Status DeviceScan::capture()
{
	ScanSessionOptions so = options_.session;
	if (!options_.icp)
		so.merger = &merger_;
	if (options_.progress)
		so.progress = [&](int done, int total) { options_.progress("view", done, total); };
	session_ = runScanSession(devices_, patterns_, calibration_, so);
	if (!session_.status.ok())
		return session_.status;
	r_.lastFrame = session_.lastFrame;
	sessionTimings();
	for (ScanView &v : session_.views) {
		viewInfo_.push_back({{"index", v.index},
				     {"turntable_deg", v.turntableRad * 180.0 / M_PI},
				     {"valid_pixels", v.validPixels},
				     {"points", v.points},
				     {"points_on_relic", v.keptPoints}});
		views_.push_back(std::move(v.cloud));
	}
	session_.views.clear();
	return {};
}

/* The session's clock into timings_ms. */
void DeviceScan::sessionTimings()
{
	const ScanSessionTimings &st = session_.timings;
	timings_["capture"] = st.captureMs;
	timings_["capture_waiting"] = st.waitMs;
	timings_["capture_brackets"] = st.bracketsMs;
	timings_["decode"] = st.decodeMs;
	timings_["triangulate"] = st.triangulateMs;
	timings_["views"] = st.loopMs;
	timings_["capture_overlapping_reconstruction"] = st.overlapMs;
	timings_["last_view_after_its_frame"] = st.lastViewMs; // the first part of after_last_frame
	timings_["last_view"] = {{"decode", st.lastView.decodeMs},
				 {"triangulate", st.lastView.triangulateMs},
				 {"crop_voxels", st.lastView.cropVoxelsMs},
				 {"outliers", st.lastView.outliersMs},
				 {"fold", st.lastView.foldMs}};
}

/* The views into one cloud: ICP over the views kept apart, or the folded voxels' averages. */
Status DeviceScan::merge()
{
	if (cancelled())
		return cancelledStatus("scan");
	const auto t = Clock::now();
	if (options_.stage)
		options_.stage("merging");
	/* Folded views had their outliers removed one by one on the worker (a statistical outlier
	 * removal over the whole merged cloud took seconds after the last frame). */
	sl::MergeOptions finish = mopt_;
	finish.outlierNeighbours = 0;
	merged_ = options_.icp ? sl::mergeTurntableViews(std::move(views_), mopt_) : sl::finishMerge(merger_, finish);
	if (!merged_.status.ok())
		return merged_.status;
	timings_["merge"] = msSince(t);
	if (options_.progress)
		options_.progress("merged", 1, 1);
	return {};
}

/* cloud.ply, and calibration.yml when asked; the files' list begun. */
Status DeviceScan::writeCloud()
{
	const auto t = Clock::now();
	if (cancelled())
		return cancelledStatus("scan");
	if (Status s = cloud::writePly(file("cloud.ply"), merged_.cloud); !s.ok())
		return s;
	timings_["write_cloud"] = msSince(t);

	files_ = nlohmann::json::array({"cloud.ply"});
	if (!intoFolder_)
		files_.push_back("manifest.json");
	if (options_.keepCalibration) {
		if (Status s = sl::writeCalibration(file("calibration.yml"), calibration_); !s.ok())
			return s;
		files_.push_back("calibration.yml");
	}
	return {};
}

/* The unfold outputs (when asked), about the turntable's axis or a sherd's own. */
Status DeviceScan::unfoldCloud()
{
	if (!options_.unfold)
		return {};
	if (cancelled())
		return cancelledStatus("scan");
	if (options_.stage)
		options_.stage("unfolding");
	unfold::UnfoldOptions uo;
	uo.axis.mode = unfold::AxisMode::GivenZ;
	/* A sherd standing in its holder is not coaxial with the table: it is unfolded about its
	 * own axis (the fragment path's, with its sd in metadata.json). */
	sherdCheck_ = checkSherd(merged_.cloud);
	timings_["sherd_check"] = sherdCheck_.ms;
	if (sherdCheck_.sherd) {
		uo.axis.mode = unfold::AxisMode::Auto;
		uo.axis.found = sherdCheck_.axis; // the check's: not estimated a second time
		log::category("sl")->info(
			"a sherd: its own axis is {:.1f} deg and {:.1f} mm off the turntable's (sd {:.2f} deg, "
			"{:.2f} mm): unfolded about it",
			sherdCheck_.offDeg, sherdCheck_.offMm, sherdCheck_.axis.sdDeg, sherdCheck_.axis.sdMm);
	}
	const auto t = Clock::now();
	uo.rows = options_.unfoldRows;
	uo.cols = options_.unfoldCols;
	std::vector<uint32_t> index(merged_.cloud.size());
	for (size_t i = 0; i < index.size(); ++i)
		index[i] = static_cast<uint32_t>(i);
	if (Status s = unfold::unfoldToFolder(merged_.cloud, index, uo, intoFolder_ ? outFolder_ : staged_->path(),
					      &unfoldSummary_);
	    !s.ok())
		return {s.code(), "unfold: " + s.message()};
	timings_["unfold"] = msSince(t);
	for (const char *f : {"unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
			      "base.png", "developed.ply", "profile.svg", "profile.png", "thickness.png",
			      "interior_unfolded.png", "interior_relief.png", "interior_relief16.png",
			      "interior_developed.ply", "metadata.json"})
		if (fs::exists(file(f)))
			files_.push_back(f);
	if (options_.progress)
		options_.progress("unfolded", 1, 1);
	if (options_.stage)
		options_.stage("saving");
	return {};
}

/* The manifest (into the result): the caller's keys, the devices, the patterns, each view, the
 * capture, the points through the merge, the timings, the files, the unfolding. */
void DeviceScan::fillManifest()
{
	timings_["total"] = msSince(options_.started);
	timings_["after_last_frame"] = msSince(session_.lastFrame);

	nlohmann::json &m = r_.manifest;
	m = options_.manifest.is_object() ? options_.manifest : nlohmann::json::object();
	m["scan_id"] = options_.scanId;
	m["devices"] = {{"turntable", devices_.turntable.description()},
			{"projector", devices_.projector.description()},
			{"camera", devices_.camera.description()},
			{"camera_format",
			 {{"width", session_.cameraFormat.width},
			  {"height", session_.cameraFormat.height},
			  {"pixels", drivers::pixelFormatName(session_.cameraFormat.format)}}}};
	m["patterns"] = patterns_.toJson();
	m["views"] = viewInfo_;
	m["capture"] = {{"frames_per_view", session_.framesPerView},
			{"frames_grabbed_per_view", session_.framesGrabbedPerView},
			{"overlap", options_.session.overlap},
			{"views_in_memory_at_most", session_.peakViewsHeld}};
	if (options_.session.meterExposure)
		m["capture"]["exposure"] = exposureJson(session_.exposure, options_.session.hdr.mode);
	m["points"] = {{"input", merged_.inputPoints},
		       {"after_crop", merged_.afterCrop},
		       {"after_voxel", merged_.afterVoxel},
		       {"final", merged_.afterOutliers},
		       {"voxel_mm", mopt_.voxelMm},
		       {"icp_accepted", merged_.icpAccepted},
		       {"icp_rejected", merged_.icpRejected}};
	m["frame"] = "turntable: Z up along the axis, origin on the axis at the plate, mm";
	m["timings_ms"] = timings_;
	m["peak_rss_kib"] = peakRssKiB();
	m["files"] = files_;
	if (!unfoldSummary_.is_null())
		m["unfold"] = unfoldManifest();
}

/* The manifest's "unfold": how it was unfolded, and a sherd's record at a glance. */
nlohmann::json DeviceScan::unfoldManifest() const
{
	nlohmann::json u = {{"axis", sherdCheck_.sherd ? "auto" : "z"},
			    {"metadata", "metadata.json"},
			    {"rows", options_.unfoldRows},
			    {"cols", options_.unfoldCols}};
	const nlohmann::json &summary = unfoldSummary_;
	if (summary.contains("mm_per_px"))
		u["mm_per_px"] = summary["mm_per_px"];
	if (!sherdCheck_.sherd)
		return u;
	/* A sherd's record at a glance: its axis (point, direction, sd) in the turntable frame,
	 * its arc, its rim's diameter +- sd and EVE when it has a rim. */
	nlohmann::json sh = {{"axis_off_turntable_deg", sherdCheck_.offDeg},
			     {"axis_off_turntable_mm", sherdCheck_.offMm}};
	if (summary.contains("axis"))
		sh["axis"] = summary["axis"];
	if (summary.contains("sherd") && summary["sherd"].is_object())
		for (const char *k : {"fragment", "arc_deg", "rim_diameter_mm", "rim_diameter_sd_mm", "rim_eve",
				      "height_mm"})
			if (summary["sherd"].contains(k))
				sh[k] = summary["sherd"][k];
	/* The faces as the unfolding told them apart (its developments' points), the wall
	 * as thickness.png measured it. */
	if (summary.contains("faces"))
		sh["faces"] = summary["faces"];
	if (summary.contains("thickness") && summary["thickness"].is_object()) {
		const nlohmann::json &th = summary["thickness"];
		sh["thickness_mm"] = {{"min", th.value("min_mm", 0.0)},
				      {"median", th.value("median_mm", 0.0)},
				      {"max", th.value("max_mm", 0.0)}};
	}
	u["sherd"] = sh;
	return u;
}

/* The scan made visible: into options.folder the caller publishes itself (the manifest comes
 * back in the result); else manifest.json written and the staging folder committed as
 * outDir/scanId. */
Status DeviceScan::publish()
{
	auto log = log::category("sl");
	if (intoFolder_) {
		log->info("scan {} reconstructed: {} points", options_.scanId, merged_.cloud.size());
		return {};
	}
	if (Status s = writeFileAtomic(staged_->file("manifest.json"), r_.manifest.dump(2) + "\n"); !s.ok())
		return s;
	if (Status s = staged_->commit(); !s.ok())
		return s;
	r_.scanDir = options_.outDir / options_.scanId;
	log->info("scan {} written: {} points", options_.scanId, merged_.cloud.size());
	return {};
}

/* The virtual rig calibrated as `relicscan calibrate --sim` does it, its poses counted in progress. */
sl::ProcamCalibrationResult calibrateRig(
    const sim::VirtualRig &rig, const std::function<void(const std::string &, int, int)> &progress)
{
	sim::SimCalibrationOptions so;
	if (progress)
		so.progress = [&](int done, int total) { progress("calibration pose", done, total); };
	return sim::calibrateSim(rig, so);
}

/* The sim scan's calibration: options.calibration read (it must have the turntable axis and be
 * for the scene rig's camera and projector sizes), or the rig calibrated now (kept with the scan
 * as calibration.yml); what the manifest says of it. */
struct SimCalibration {
	Status status;
	sl::Calibration calibration;
	nlohmann::json info;     // the manifest's "calibration"
	bool calibrated = false; // on the rig, here
};

SimCalibration simCalibration(const SimScanOptions &options, const sim::SceneConfig &scene,
			      const sim::VirtualRig &rig)
{
	SimCalibration r;
	sl::Calibration &calib = r.calibration;
	if (!options.calibration.empty()) {
		sl::CalibrationReadResult cr = sl::readCalibration(options.calibration);
		if (!cr.status.ok()) {
			r.status = cr.status;
			return r;
		}
		calib = cr.calibration;
		if (!calib.hasAxis) {
			r.status = {StatusCode::BadInput, options.calibration.string() + " has no turntable axis (calibrate with --sim)"};
			return r;
		}
		if (calib.camera.width != scene.rig.camera.width || calib.camera.height != scene.rig.camera.height ||
		    calib.projector.width != scene.rig.projector.width || calib.projector.height != scene.rig.projector.height) {
			r.status = {StatusCode::BadInput, options.calibration.string() + " is for another camera or projector size than the scene's rig"};
			return r;
		}
		r.info = {{"source", options.calibration.string()}};
	} else {
		const sl::ProcamCalibrationResult c = calibrateRig(rig, options.progress);
		if (!c.status.ok()) {
			r.status = c.status;
			return r;
		}
		calib = c.calibration;
		r.calibrated = true;
		r.info = {{"source", "calibrated on the virtual rig"}, {"file", "calibration.yml"}, {"poses", c.posesUsed}};
	}
	r.info.update(calibrationJson(calib));
	return r;
}

} // namespace

SimCalibrateResult runSimCalibrate(const SimCalibrateOptions &options)
{
	SimCalibrateResult r;
	LoadedScene ls = loadSceneOrDefault(options.scene);
	if (!ls.status.ok()) {
		r.status = ls.status;
		return r;
	}
	const auto t0 = Clock::now();
	const sim::VirtualRig rig(ls.scene);
	const sl::ProcamCalibrationResult c = calibrateRig(rig, options.progress);
	if (!c.status.ok()) {
		r.status = c.status;
		return r;
	}
	if (Status st = sl::writeCalibration(options.output, c.calibration); !st.ok()) {
		r.status = st;
		return r;
	}
	r.summary = calibrationJson(c.calibration);
	r.summary["poses"] = c.posesUsed;
	r.summary["projector_points"] = c.projectorPoints;
	r.summary["axis_fit_rms_mm"] = c.axisRmsMm;
	r.summary["time_ms"] = msSince(t0);
	return r;
}

SimScanResult runDeviceScan(const ScanDevices &devices, const sl::PatternSet &patterns,
			    const sl::Calibration &calibration, const DeviceScanOptions &options, StagedDir *staged)
{
	SimScanResult r;
	DeviceScan scan(devices, patterns, calibration, options, staged, r);
	if (r.status = scan.openOutput(); !r.status.ok())
		return r;
	if (r.status = scan.capture(); !r.status.ok())
		return r;
	if (r.status = scan.merge(); !r.status.ok())
		return r;
	if (r.status = scan.writeCloud(); !r.status.ok())
		return r;
	if (r.status = scan.unfoldCloud(); !r.status.ok())
		return r;
	scan.fillManifest();
	r.status = scan.publish();
	return r;
}

SimScanResult runSimScan(const SimScanOptions &options)
{
	SimScanResult r;
	const auto tStart = Clock::now();
	nlohmann::json timings = nlohmann::json::object();
	LoadedScene ls = loadSceneOrDefault(options.scene);
	if (!ls.status.ok()) {
		r.status = ls.status;
		return r;
	}
	sim::SceneConfig &scene = ls.scene;
	if (options.views < 0 || options.views > 360) {
		r.status = {StatusCode::InvalidArgument, "--views must be in 1..360"};
		return r;
	}
	if (options.views > 0)
		scene.views = options.views;
	const std::string scanId = options.scanId.empty() ? "sim-" + utcStamp() : options.scanId;
	StagedDir staged;
	if (Status st = staged.open(options.outDir / scanId); !st.ok()) {
		r.status = st;
		return r;
	}

	/* The virtual rig as devices: the scan below drives them as it would drive real ones. */
	auto t = Clock::now();
	auto world = std::make_shared<sim::SimWorld>(scene);
	const sim::VirtualRig &rig = world->rig();
	timings["rig_setup"] = msSince(t);

	/* Calibration: given, or on the rig now (and kept with the scan). */
	t = Clock::now();
	const SimCalibration calibration = simCalibration(options, scene, rig);
	if (!calibration.status.ok()) {
		r.status = calibration.status;
		return r;
	}
	timings["calibration"] = msSince(t);

	auto ps = sl::makePatternSet(sim::rigPatternOptions(scene.rig, false));
	if (!ps.status.ok()) {
		r.status = ps.status;
		return r;
	}

	/* The "sim" devices from the drivers' factory, over this scene's world. */
	struct WorldScope {
		explicit WorldScope(std::shared_ptr<sim::SimWorld> w) { sim::setSimWorld(std::move(w)); }
		~WorldScope() { sim::setSimWorld(nullptr); }
	} worldScope(world);
	if (int e = sim::registerSimBackends(); e < 0) {
		r.status = {StatusCode::Internal, "registering the sim devices: " + drivers::errorName(e)};
		return r;
	}
	drivers::TurntableConfig tc;
	tc.device = "sim";
	tc.stepper.microsteps = 256; // 0.007 deg steps (the view angles are the table's, whatever the step)
	drivers::CameraConfig cc;
	cc.device = "sim";
	if (!options.meterExposure && options.cameraExposureUs > 0)
		cc.controls.exposureUs = options.cameraExposureUs;
	drivers::ProjectorConfig pc;
	pc.device = "sim";
	auto table = drivers::createTurntable(tc);
	auto camera = drivers::createCamera(cc);
	auto projector = drivers::createProjector(pc);
	for (const std::string *why : {table ? nullptr : &table.message(), camera ? nullptr : &camera.message(),
				       projector ? nullptr : &projector.message()})
		if (why) {
			r.status = {StatusCode::Internal, "sim devices: " + *why};
			return r;
		}

	DeviceScanOptions d;
	d.outDir = options.outDir;
	d.scanId = scanId;
	d.session.views = scene.views;
	d.session.cameraFormat = {static_cast<uint32_t>(scene.rig.camera.width),
				  static_cast<uint32_t>(scene.rig.camera.height), drivers::PixelFormat::Rgb8, 15.0};
	d.session.decode.gamma = 1.0 / scene.rig.cameraGamma;
	d.session.crop.voxelMm = options.voxelMm;
	d.session.reflectance = options.reflectance;
	d.session.crop.maxRadiusMm = std::min(d.session.crop.maxRadiusMm, scene.rig.plateRadiusMm);
	d.session.meterExposure = options.meterExposure;
	d.session.startExposureUs = scene.rig.nominalExposureUs;
	d.session.exposureLimits.maxUs = scene.rig.maxExposureUs;
	d.session.exposureLimits.maxGain = scene.rig.maxGain;
	d.session.hdr.mode = options.meterExposure ? options.hdr : sl::HdrMode::Off;
	d.icp = options.icp;
	d.unfold = options.unfold;
	d.keepCalibration = calibration.calibrated;
	d.started = tStart;
	d.progress = options.progress;
	d.manifest["scene"] = {{"name", scene.name},
			       {"file", options.scene.empty() ? "built-in" : options.scene.string()},
			       {"camera", {scene.rig.camera.width, scene.rig.camera.height}},
			       {"projector", {scene.rig.projector.width, scene.rig.projector.height}}};
	d.manifest["calibration"] = calibration.info;
	d.manifest["timings_ms"] = timings;
	return runDeviceScan({**table, **projector, **camera}, ps.set, calibration.calibration, d, &staged);
}

} // namespace relicscan::station

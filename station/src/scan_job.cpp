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
	sim::SimCalibrationOptions so;
	if (options.progress)
		so.progress = [&](int done, int total) { options.progress("calibration pose", done, total); };
	const sl::ProcamCalibrationResult c = sim::calibrateSim(rig, so);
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
	auto log = log::category("sl");
	StagedDir own;
	const bool intoFolder = !staged && !options.folder.empty();
	auto file = [&](const char *name) { return intoFolder ? options.folder / name : staged->file(name); };
	const fs::path outFolder = intoFolder ? options.folder : fs::path();
	if (!staged && !intoFolder) {
		if (options.scanId.empty()) {
			r.status = {StatusCode::InvalidArgument, "scan: no scan id"};
			return r;
		}
		if (Status st = own.open(options.outDir / options.scanId); !st.ok()) {
			r.status = st;
			return r;
		}
		staged = &own;
	}
	nlohmann::json timings = nlohmann::json::object();
	if (options.manifest.is_object() && options.manifest.contains("timings_ms"))
		timings = options.manifest["timings_ms"];
	auto t = Clock::now();

	/* Capture and reconstruct each view, the next view's capture overlapping this one's decoding. */
	ScanSessionOptions so = options.session;
	/* Without ICP (which needs the views apart) each view is folded into the merge's voxel grid
	 * as it is reconstructed. */
	sl::MergeOptions mopt = options.session.crop;
	mopt.icp = options.icp;
	sl::VoxelMerger merger(mopt.voxelMm);
	if (!options.icp)
		so.merger = &merger;
	if (options.progress)
		so.progress = [&](int done, int total) { options.progress("view", done, total); };
	ScanSessionResult session = runScanSession(devices, patterns, calibration, so);
	if (!session.status.ok()) {
		r.status = session.status;
		return r;
	}
	r.lastFrame = session.lastFrame;
	const ScanSessionTimings &st = session.timings;
	timings["capture"] = st.captureMs;
	timings["capture_waiting"] = st.waitMs;
	timings["capture_brackets"] = st.bracketsMs;
	timings["decode"] = st.decodeMs;
	timings["triangulate"] = st.triangulateMs;
	timings["views"] = st.loopMs;
	timings["capture_overlapping_reconstruction"] = st.overlapMs;
	timings["last_view_after_its_frame"] = st.lastViewMs; // the first part of after_last_frame
	timings["last_view"] = {{"decode", st.lastView.decodeMs},
				{"triangulate", st.lastView.triangulateMs},
				{"crop_voxels", st.lastView.cropVoxelsMs},
				{"outliers", st.lastView.outliersMs},
				{"fold", st.lastView.foldMs}};
	nlohmann::json viewInfo = nlohmann::json::array();
	std::vector<cloud::PointCloud> views;
	for (ScanView &v : session.views) {
		viewInfo.push_back({{"index", v.index},
				    {"turntable_deg", v.turntableRad * 180.0 / M_PI},
				    {"valid_pixels", v.validPixels},
				    {"points", v.points},
				    {"points_on_relic", v.keptPoints}});
		views.push_back(std::move(v.cloud));
	}
	session.views.clear();

	const std::atomic<bool> *cancel = options.session.cancel;
	auto cancelled = [&] { return cancel && cancel->load(); };
	if (cancelled()) {
		r.status = cancelledStatus("scan");
		return r;
	}
	t = Clock::now();
	if (options.stage)
		options.stage("merging");
	/* Folded views had their outliers removed one by one on the worker (a statistical outlier
	 * removal over the whole merged cloud took seconds after the last frame). */
	sl::MergeOptions finish = mopt;
	finish.outlierNeighbours = 0;
	sl::MergeResult merged =
		options.icp ? sl::mergeTurntableViews(std::move(views), mopt) : sl::finishMerge(merger, finish);
	if (!merged.status.ok()) {
		r.status = merged.status;
		return r;
	}
	timings["merge"] = msSince(t);
	if (options.progress)
		options.progress("merged", 1, 1);

	t = Clock::now();
	if (cancelled()) {
		r.status = cancelledStatus("scan");
		return r;
	}
	if (Status s = cloud::writePly(file("cloud.ply"), merged.cloud); !s.ok()) {
		r.status = s;
		return r;
	}
	timings["write_cloud"] = msSince(t);

	nlohmann::json files = nlohmann::json::array({"cloud.ply"});
	if (!intoFolder)
		files.push_back("manifest.json");
	if (options.keepCalibration) {
		if (Status s = sl::writeCalibration(file("calibration.yml"), calibration); !s.ok()) {
			r.status = s;
			return r;
		}
		files.push_back("calibration.yml");
	}
	nlohmann::json unfoldSummary;
	SherdCheck sherdCheck;
	if (options.unfold) {
		t = Clock::now();
		if (cancelled()) {
			r.status = cancelledStatus("scan");
			return r;
		}
		if (options.stage)
			options.stage("unfolding");
		unfold::UnfoldOptions uo;
		uo.axis.mode = unfold::AxisMode::GivenZ;
		/* A sherd standing in its holder is not coaxial with the table: it is unfolded about its
		 * own axis (the fragment path's, with its sd in metadata.json). */
		t = Clock::now();
		sherdCheck = checkSherd(merged.cloud);
		timings["sherd_check"] = sherdCheck.ms;
		if (sherdCheck.sherd) {
			uo.axis.mode = unfold::AxisMode::Auto;
			uo.axis.found = sherdCheck.axis; // the check's: not estimated a second time
			log->info("a sherd: its own axis is {:.1f} deg and {:.1f} mm off the turntable's (sd {:.2f} deg, "
				  "{:.2f} mm): unfolded about it",
				  sherdCheck.offDeg, sherdCheck.offMm, sherdCheck.axis.sdDeg, sherdCheck.axis.sdMm);
		}
		t = Clock::now();
		uo.rows = options.unfoldRows;
		uo.cols = options.unfoldCols;
		std::vector<uint32_t> index(merged.cloud.size());
		for (size_t i = 0; i < index.size(); ++i)
			index[i] = static_cast<uint32_t>(i);
		if (Status s = unfold::unfoldToFolder(merged.cloud, index, uo, intoFolder ? outFolder : staged->path(), &unfoldSummary); !s.ok()) {
			r.status = {s.code(), "unfold: " + s.message()};
			return r;
		}
		timings["unfold"] = msSince(t);
		for (const char *f : {"unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
				      "base.png", "developed.ply", "profile.svg", "profile.png", "thickness.png",
				      "interior_unfolded.png", "interior_relief.png", "interior_relief16.png",
				      "interior_developed.ply", "metadata.json"})
			if (fs::exists(file(f)))
				files.push_back(f);
		if (options.progress)
			options.progress("unfolded", 1, 1);
		if (options.stage)
			options.stage("saving");
	}
	timings["total"] = msSince(options.started);
	timings["after_last_frame"] = msSince(session.lastFrame);

	nlohmann::json &m = r.manifest;
	m = options.manifest.is_object() ? options.manifest : nlohmann::json::object();
	m["scan_id"] = options.scanId;
	m["devices"] = {{"turntable", devices.turntable.description()},
			{"projector", devices.projector.description()},
			{"camera", devices.camera.description()},
			{"camera_format",
			 {{"width", session.cameraFormat.width},
			  {"height", session.cameraFormat.height},
			  {"pixels", drivers::pixelFormatName(session.cameraFormat.format)}}}};
	m["patterns"] = patterns.toJson();
	m["views"] = viewInfo;
	m["capture"] = {{"frames_per_view", session.framesPerView},
			{"frames_grabbed_per_view", session.framesGrabbedPerView},
			{"overlap", options.session.overlap},
			{"views_in_memory_at_most", session.peakViewsHeld}};
	if (options.session.meterExposure)
		m["capture"]["exposure"] = exposureJson(session.exposure, options.session.hdr.mode);
	m["points"] = {{"input", merged.inputPoints},
		       {"after_crop", merged.afterCrop},
		       {"after_voxel", merged.afterVoxel},
		       {"final", merged.afterOutliers},
		       {"voxel_mm", mopt.voxelMm},
		       {"icp_accepted", merged.icpAccepted},
		       {"icp_rejected", merged.icpRejected}};
	m["frame"] = "turntable: Z up along the axis, origin on the axis at the plate, mm";
	m["timings_ms"] = timings;
	m["peak_rss_kib"] = peakRssKiB();
	m["files"] = files;
	if (!unfoldSummary.is_null()) {
		m["unfold"] = {{"axis", sherdCheck.sherd ? "auto" : "z"},
			       {"metadata", "metadata.json"},
			       {"rows", options.unfoldRows},
			       {"cols", options.unfoldCols}};
		if (unfoldSummary.contains("mm_per_px"))
			m["unfold"]["mm_per_px"] = unfoldSummary["mm_per_px"];
		/* A sherd's record at a glance: its axis (point, direction, sd) in the turntable frame,
		 * its arc, its rim's diameter +- sd and EVE when it has a rim. */
		if (sherdCheck.sherd) {
			nlohmann::json sh = {{"axis_off_turntable_deg", sherdCheck.offDeg},
					     {"axis_off_turntable_mm", sherdCheck.offMm}};
			if (unfoldSummary.contains("axis"))
				sh["axis"] = unfoldSummary["axis"];
			if (unfoldSummary.contains("sherd") && unfoldSummary["sherd"].is_object())
				for (const char *k : {"fragment", "arc_deg", "rim_diameter_mm", "rim_diameter_sd_mm", "rim_eve",
						      "height_mm"})
					if (unfoldSummary["sherd"].contains(k))
						sh[k] = unfoldSummary["sherd"][k];
			/* The faces as the unfolding told them apart (its developments' points), the wall
			 * as thickness.png measured it. */
			if (unfoldSummary.contains("faces"))
				sh["faces"] = unfoldSummary["faces"];
			if (unfoldSummary.contains("thickness") && unfoldSummary["thickness"].is_object()) {
				const nlohmann::json &th = unfoldSummary["thickness"];
				sh["thickness_mm"] = {{"min", th.value("min_mm", 0.0)},
						      {"median", th.value("median_mm", 0.0)},
						      {"max", th.value("max_mm", 0.0)}};
			}
			m["unfold"]["sherd"] = sh;
		}
	}
	if (intoFolder) {
		log->info("scan {} reconstructed: {} points", options.scanId, merged.cloud.size());
		return r;
	}
	if (Status s = writeFileAtomic(staged->file("manifest.json"), m.dump(2) + "\n"); !s.ok()) {
		r.status = s;
		return r;
	}
	if (Status s = staged->commit(); !s.ok()) {
		r.status = s;
		return r;
	}
	r.scanDir = options.outDir / options.scanId;
	log->info("scan {} written: {} points", options.scanId, merged.cloud.size());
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
	sl::Calibration calib;
	nlohmann::json calibInfo;
	bool calibrated = false;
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
		calibInfo = {{"source", options.calibration.string()}};
	} else {
		sim::SimCalibrationOptions so;
		if (options.progress)
			so.progress = [&](int done, int total) { options.progress("calibration pose", done, total); };
		const sl::ProcamCalibrationResult c = sim::calibrateSim(rig, so);
		if (!c.status.ok()) {
			r.status = c.status;
			return r;
		}
		calib = c.calibration;
		calibrated = true;
		calibInfo = {{"source", "calibrated on the virtual rig"}, {"file", "calibration.yml"}, {"poses", c.posesUsed}};
	}
	calibInfo.update(calibrationJson(calib));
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
	d.keepCalibration = calibrated;
	d.started = tStart;
	d.progress = options.progress;
	d.manifest["scene"] = {{"name", scene.name},
			       {"file", options.scene.empty() ? "built-in" : options.scene.string()},
			       {"camera", {scene.rig.camera.width, scene.rig.camera.height}},
			       {"projector", {scene.rig.projector.width, scene.rig.projector.height}}};
	d.manifest["calibration"] = calibInfo;
	d.manifest["timings_ms"] = timings;
	return runDeviceScan({**table, **projector, **camera}, ps.set, calib, d, &staged);
}

} // namespace relicscan::station

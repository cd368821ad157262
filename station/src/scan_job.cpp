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
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sim_calibration.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/merge_views.h"
#include "relicscan/sl/triangulate.h"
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
		{"turntable_axis_direction", {c.axisDirection.x(), c.axisDirection.y(), c.axisDirection.z()}}};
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

SimScanResult runSimScan(const SimScanOptions &options)
{
	SimScanResult r;
	auto log = log::category("sl");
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

	auto t = Clock::now();
	const sim::VirtualRig rig(scene);
	timings["rig_setup"] = msSince(t);

	/* Calibration: given, or on the rig now (and kept with the scan). */
	t = Clock::now();
	sl::Calibration calib;
	nlohmann::json calibInfo;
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
		if (Status st = sl::writeCalibration(staged.file("calibration.yml"), calib); !st.ok()) {
			r.status = st;
			return r;
		}
		calibInfo = {{"source", "calibrated on the virtual rig"}, {"file", "calibration.yml"}, {"poses", c.posesUsed}};
	}
	calibInfo.update(calibrationJson(calib));
	timings["calibration"] = msSince(t);

	/* Capture and reconstruct each view; only one view's frames are held at a time. */
	auto ps = sl::makePatternSet(sim::rigPatternOptions(scene.rig, false));
	if (!ps.status.ok()) {
		r.status = ps.status;
		return r;
	}
	sl::DecodeOptions dopt;
	dopt.gamma = 1.0 / scene.rig.cameraGamma;
	const sl::Triangulator triangulator(calib);
	sl::MergeOptions mopt;
	mopt.voxelMm = options.voxelMm;
	mopt.icp = options.icp;
	mopt.maxRadiusMm = std::min(mopt.maxRadiusMm, scene.rig.plateRadiusMm);
	std::vector<cloud::PointCloud> views;
	nlohmann::json viewInfo = nlohmann::json::array();
	double tRender = 0, tDecode = 0, tTriangulate = 0;
	sl::DecodeResult decoded;
	for (int k = 0; k < scene.views; ++k) {
		const double angle = 2.0 * M_PI * k / scene.views;
		t = Clock::now();
		const sim::ViewGeometry view = rig.computeView(angle);
		std::vector<sl::Image> frames = sim::captureSequence(rig, view, ps.set, 100000ull * (k + 1));
		const sl::Image colour = rig.renderColor(view, 255, 100000ull * (k + 1) + 99999);
		tRender += msSince(t);
		t = Clock::now();
		std::vector<const sl::Image *> ptrs;
		for (const auto &f : frames)
			ptrs.push_back(&f);
		sl::decodeInto(ps.set, ptrs, dopt, decoded);
		if (!decoded.status.ok()) {
			r.status = decoded.status;
			return r;
		}
		frames.clear();
		tDecode += msSince(t);
		t = Clock::now();
		sl::TriangulateResult tr = triangulator.triangulate(decoded, &colour);
		if (!tr.status.ok()) {
			r.status = tr.status;
			return r;
		}
		/* Cropped and downsampled per view, so that a scan holds about one voxel grid's worth. */
		cloud::PointCloud tt = sl::voxelDownsample(
			sl::cropToRelic(sl::toTurntableFrame(tr.cloud, calib, angle), mopt), mopt.voxelMm);
		tTriangulate += msSince(t);
		viewInfo.push_back({{"index", k},
				    {"turntable_deg", angle * 180.0 / M_PI},
				    {"valid_pixels", decoded.validCount},
				    {"points", tr.cloud.size()},
				    {"points_on_relic", tt.size()}});
		views.push_back(std::move(tt));
		if (options.progress)
			options.progress("view", k + 1, scene.views);
	}
	timings["render"] = tRender;
	timings["decode"] = tDecode;
	timings["triangulate"] = tTriangulate;

	t = Clock::now();
	sl::MergeResult merged = sl::mergeTurntableViews(std::move(views), mopt);
	if (!merged.status.ok()) {
		r.status = merged.status;
		return r;
	}
	timings["merge"] = msSince(t);
	if (options.progress)
		options.progress("merged", 1, 1);

	t = Clock::now();
	if (Status st = cloud::writePly(staged.file("cloud.ply"), merged.cloud); !st.ok()) {
		r.status = st;
		return r;
	}
	timings["write_cloud"] = msSince(t);

	nlohmann::json files = nlohmann::json::array({"cloud.ply", "manifest.json"});
	if (calibInfo.contains("file"))
		files.push_back("calibration.yml");
	nlohmann::json unfoldSummary;
	if (options.unfold) {
		t = Clock::now();
		unfold::UnfoldOptions uo;
		uo.axis.mode = unfold::AxisMode::GivenZ;
		std::vector<uint32_t> index(merged.cloud.size());
		for (size_t i = 0; i < index.size(); ++i)
			index[i] = static_cast<uint32_t>(i);
		if (Status st = unfold::unfoldToFolder(merged.cloud, index, uo, staged.path(), &unfoldSummary); !st.ok()) {
			r.status = {st.code(), "unfold: " + st.message()};
			return r;
		}
		timings["unfold"] = msSince(t);
		for (const char *f : {"unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
				      "developed.ply", "metadata.json"})
			if (fs::exists(staged.file(f)))
				files.push_back(f);
		if (options.progress)
			options.progress("unfolded", 1, 1);
	}
	timings["total"] = msSince(tStart);

	nlohmann::json &m = r.manifest;
	m["scan_id"] = scanId;
	m["scene"] = {{"name", scene.name}, {"file", options.scene.empty() ? "built-in" : options.scene.string()},
		      {"camera", {scene.rig.camera.width, scene.rig.camera.height}},
		      {"projector", {scene.rig.projector.width, scene.rig.projector.height}}};
	m["calibration"] = calibInfo;
	m["patterns"] = ps.set.toJson();
	m["views"] = viewInfo;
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
	if (!unfoldSummary.is_null())
		m["unfold"] = {{"axis", "z"}, {"metadata", "metadata.json"}};
	if (Status st = writeFileAtomic(staged.file("manifest.json"), m.dump(2) + "\n"); !st.ok()) {
		r.status = st;
		return r;
	}
	if (Status st = staged.commit(); !st.ok()) {
		r.status = st;
		return r;
	}
	r.scanDir = options.outDir / scanId;
	log->info("scan {} written: {} points", scanId, merged.cloud.size());
	return r;
}

} // namespace relicscan::station

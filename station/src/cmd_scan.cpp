/* relicscan scan --sim: the one-button scan on the virtual rig. */
#include <cstdio>
#include <cstdlib>
#include <map>

#include <nlohmann/json.hpp>

#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"
#include "scan_job.h"

namespace relicscan::station {

namespace {

struct ScanArgs {
	bool sim = false, quiet = false, icp = false, noUnfold = false;
	std::string scene, calibration, out, id, colour = "reflectance";
	std::string exposure = "auto", hdr = "auto";
	int views = 0;
	double voxel = 0.25;
};

} // namespace

void addScanCommand(CLI::App &app, int &exitCode)
{
	auto args = std::make_shared<ScanArgs>();
	CLI::App *cmd = app.add_subcommand("scan", kScanSummary);
	cmd->add_flag("--sim", args->sim, "on the virtual rig (the only rig this command drives so far)");
	cmd->add_option("--scene", args->scene, "virtual rig scene file (TOML); default: a decorated jar");
	cmd->add_option("--calibration", args->calibration, "calibration file; default: calibrate first");
	cmd->add_option("--out", args->out, "folder that receives <scan-id>/")->required();
	cmd->add_option("--id", args->id, "scan id (default sim-<UTC time>)");
	cmd->add_option("--views", args->views, "turntable views (default: the scene's)");
	cmd->add_option("--voxel", args->voxel, "voxel size of the merged cloud (mm, 0 = none)")->capture_default_str();
	cmd->add_flag("--icp", args->icp, "refine the views with ICP (rejected when it drifts)");
	cmd->add_option("--colour", args->colour,
			"the points' colour: reflectance (the projector's light divided out, white-balanced) or white "
			"(the white frame as captured)")
		->check(CLI::IsMember({"reflectance", "white"}))
		->capture_default_str();
	cmd->add_flag("--no-unfold", args->noUnfold, "stop after the merged cloud");
	cmd->add_option("--exposure", args->exposure,
			"\"auto\": metered per relic at view 0 and locked (default); microseconds: fixed; "
			"\"camera\": the camera's own auto exposure (its controls not set)");
	cmd->add_option("--hdr", args->hdr, "exposure bracketing: auto (default), off, 2 or 3 exposures per view");
	cmd->add_flag("-q,--quiet", args->quiet, "no progress");
	cmd->callback([args, &exitCode] {
		if (!args->sim) {
			exitCode = reportError({StatusCode::InvalidArgument,
						"scan needs --sim (the hardware scan runs in the daemon)"});
			return;
		}
		if (args->voxel < 0 || args->voxel > 10) {
			exitCode = reportError({StatusCode::InvalidArgument, "--voxel must be in 0..10 mm"});
			return;
		}
		SimScanOptions o;
		if (args->exposure == "auto") {
			o.meterExposure = true;
		} else if (args->exposure == "camera") {
			o.meterExposure = false;
		} else {
			char *end = nullptr;
			const double us = std::strtod(args->exposure.c_str(), &end);
			if (end == args->exposure.c_str() || *end != '\0' || !(us >= 1 && us <= 10'000'000)) {
				exitCode = reportError({StatusCode::InvalidArgument,
							"--exposure must be auto, camera or microseconds (1..10000000)"});
				return;
			}
			o.meterExposure = false;
			o.cameraExposureUs = us;
		}
		const std::map<std::string, sl::HdrMode> hdrModes = {
			{"auto", sl::HdrMode::Auto}, {"off", sl::HdrMode::Off}, {"2", sl::HdrMode::Two}, {"3", sl::HdrMode::Three}};
		if (!hdrModes.count(args->hdr)) {
			exitCode = reportError({StatusCode::InvalidArgument, "--hdr must be auto, off, 2 or 3"});
			return;
		}
		o.hdr = hdrModes.at(args->hdr);
		if (!o.meterExposure && o.hdr != sl::HdrMode::Off && o.hdr != sl::HdrMode::Auto) {
			exitCode = reportError({StatusCode::InvalidArgument, "--hdr 2 or 3 needs --exposure auto (the metered base)"});
			return;
		}
		Progress progress(args->quiet);
		o.scene = args->scene;
		o.calibration = args->calibration;
		o.outDir = args->out;
		o.scanId = args->id;
		o.views = args->views;
		o.icp = args->icp;
		o.voxelMm = args->voxel;
		o.reflectance = args->colour == "reflectance";
		o.unfold = !args->noUnfold;
		o.progress = [&](const std::string &stage, int done, int total) {
			progress.stage(stage + " " + std::to_string(done) + "/" + std::to_string(total));
		};
		SimScanResult r = runSimScan(o);
		progress.done();
		if (!r.status.ok()) {
			exitCode = reportError(r.status);
			return;
		}
		std::printf("%s: %zu points from %zu views in %.1f s\n", r.scanDir.c_str(),
			    r.manifest["points"]["final"].get<size_t>(), r.manifest["views"].size(),
			    r.manifest["timings_ms"]["total"].get<double>() / 1000.0);
		if (const nlohmann::json &e = r.manifest["capture"]; e.contains("exposure"))
			std::printf("exposure %.0f us, gain %.2f, %zu exposure(s) per view (%s), %d frames a view\n",
				    e["exposure"]["exposure_us"].get<double>(), e["exposure"]["gain"].get<double>(),
				    e["exposure"]["brackets"].size(), e["exposure"]["hdr_reason"].get<std::string>().c_str(),
				    e["frames_grabbed_per_view"].get<int>());
		exitCode = 0;
	});
}

} // namespace relicscan::station

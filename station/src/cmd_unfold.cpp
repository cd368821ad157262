#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/units.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"
#include "relicscan/unfold/unfold_outputs.h"

namespace relicscan::station {

namespace {

struct UnfoldArgs {
	std::string input;
	std::string out;
	int rows = 20, cols = 36;
	std::string guide = "axis", split = "auto", method = "paper", relief = "smooth";
	double meshDensity = 0.0;
	double rotate = 0.0;
	std::string filter = "0:1";
	std::string axis = "auto";
	std::string units = "mm";
	double mmPerPx = 0.0, dpi = 0.0, eps = 0.0;
	int threads = 0;
	bool quiet = false, json = false, flip = false;
};

Status parseFilter(const std::string &s, double &lo, double &hi)
{
	const size_t colon = s.find(':');
	try {
		if (colon == std::string::npos)
			throw std::invalid_argument(s);
		size_t a = 0, b = 0;
		lo = std::stod(s.substr(0, colon), &a);
		hi = std::stod(s.substr(colon + 1), &b);
		if (a != colon || b != s.size() - colon - 1)
			throw std::invalid_argument(s);
	} catch (const std::exception &) {
		return {StatusCode::InvalidArgument, "--filter expects LO:HI (e.g. 0.2:1), got '" + s + "'"};
	}
	if (!(lo >= 0.0 && hi <= 1.0 && lo <= hi))
		return {StatusCode::InvalidArgument,
			"--filter range must lie within [0, 1] with LO <= HI, got '" + s + "'"};
	return {};
}

Status parseAxis(const std::string &s, unfold::AxisOptions &axis)
{
	if (s == "auto") {
		axis.mode = unfold::AxisMode::Auto;
		return {};
	}
	if (s == "z" || s == "Z") {
		axis.mode = unfold::AxisMode::GivenZ;
		return {};
	}
	std::vector<double> v;
	std::stringstream ss(s);
	std::string item;
	try {
		while (std::getline(ss, item, ','))
			v.push_back(std::stod(item));
	} catch (const std::exception &) {
		v.clear();
	}
	if (v.size() != 6)
		return {StatusCode::InvalidArgument,
			"--axis expects auto, z, or X,Y,Z,DX,DY,DZ (six numbers), got '" + s + "'"};
	axis.mode = unfold::AxisMode::Given;
	axis.point = Eigen::Vector3d(v[0], v[1], v[2]);
	axis.direction = Eigen::Vector3d(v[3], v[4], v[5]);
	if (!(axis.direction.norm() > 0) || !axis.direction.allFinite() || !axis.point.allFinite())
		return {StatusCode::InvalidArgument, "--axis direction must be a non-zero vector"};
	return {};
}

int runUnfold(const UnfoldArgs &a)
{
	using Clock = std::chrono::steady_clock;
	unfold::UnfoldOptions options;
	options.rows = a.rows;
	options.cols = a.cols;
	/* CLI11 checked the names (IsMember). */
	options.guide = unfold::guideModeFromName(a.guide).value_or(unfold::GuideMode::Axis);
	options.split = unfold::splitModeFromName(a.split).value_or(unfold::SplitMode::Auto);
	options.method = unfold::methodFromName(a.method).value_or(unfold::Method::Paper);
	options.rotateDeg = a.rotate;
	options.epsMm = a.eps;
	options.flip = a.flip;
	if (Status s = parseFilter(a.filter, options.filterLo, options.filterHi); !s.ok())
		return reportError(s);
	if (Status s = parseAxis(a.axis, options.axis); !s.ok())
		return reportError(s);
	cloud::LengthUnit unit = cloud::LengthUnit::Millimetre;
	if (!cloud::parseLengthUnit(a.units, unit))
		return reportError({StatusCode::InvalidArgument, "--units expects mm, cm or m, got '" + a.units + "'"});
	options.axis.point *= cloud::millimetresPer(unit); // given in the input's units
	if (Status s = unfold::validateOptions(options); !s.ok())
		return reportError({s.code(), "--" + s.message()});
	if (a.mmPerPx < 0 || a.dpi < 0 || a.eps < 0)
		return reportError({StatusCode::InvalidArgument, "--mm-per-px, --dpi and --eps must be positive"});
	if (!(a.meshDensity >= 0.0) || !std::isfinite(a.meshDensity) || a.meshDensity > 10000.0)
		return reportError({StatusCode::InvalidArgument,
				    "--mesh-density must be a number of samples per mm^2 between 0 (automatic) and 10000"});
	if (a.threads > 0)
		cv::setNumThreads(a.threads);

	Progress progress(a.quiet);
	options.progress = [&](const char *stage) { progress.stage(stage); };

	StagedDir staged;
	if (Status s = staged.open(a.out); !s.ok())
		return reportError(s);

	auto t0 = Clock::now();
	progress.stage("reading");
	cloud::ReadCloudOptions readOptions;
	readOptions.sampleMeshes = true; // a mesh is sampled on its faces, not read as its vertices
	readOptions.meshDensityPerMm2 = a.meshDensity;
	readOptions.millimetresPerUnit = cloud::millimetresPer(unit); // scaled as read, before a mesh is sampled
	cloud::ReadCloudResult input = cloud::readCloud(a.input, readOptions);
	if (input.status.ok()) /* a mesh's size from its vertices: a few samples may miss its ends */
		input.status = input.meshSampled ? cloud::checkExtent(input.meshAcrossMm, unit)
						 : cloud::checkCloudExtent(input.cloud, unit);
	if (!input.status.ok()) {
		progress.done();
		return reportError(input.status);
	}
	unfold::OutputContext ctx;
	ctx.input = a.input;
	ctx.pointsIn = input.pointsInFile;
	ctx.sourceIndex = &input.sourceIndex;
	ctx.meshSampled = input.meshSampled;
	ctx.meshVertices = input.meshVertices;
	ctx.meshTriangles = input.meshTriangles;
	ctx.meshDensityPerMm2 = input.meshDensityPerMm2;
	ctx.meshAreaMm2 = input.meshAreaMm2;
	if (input.meshSampled)
		ctx.pointsIn = input.cloud.size();
	ctx.timingsMs["read"] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();

	unfold::Unfolder unfolder;
	unfolder.setCloud(std::move(input.cloud));
	unfold::UnfoldResult result = unfolder.run(options);
	if (!result.status.ok()) {
		progress.done();
		return reportError(result.status);
	}
	progress.stage("images and files");
	unfold::RasterOptions ro;
	ro.mmPerPx = a.mmPerPx;
	ro.dpi = a.dpi;
	ro.reliefSource = a.relief == "patch" ? unfold::ReliefSource::Patch : unfold::ReliefSource::Smooth;
	nlohmann::json meta;
	unfold::RasterResult raster;
	if (Status s = unfold::writeUnfoldOutputs(staged.path(), unfolder.cloud(), options, result, ro, ctx,
						  &meta, &raster);
	    !s.ok()) {
		progress.done();
		return reportError(s);
	}
	progress.stage("saving");
	if (Status s = staged.commit(); !s.ok()) {
		progress.done();
		return reportError(s);
	}
	progress.done();
	if (a.json) {
		meta.erase("control_points");
		meta.erase("developed_control_points");
		meta.erase("developed_seam_left");
		meta["output"] = a.out;
		meta["files"] = {"unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
				 "developed.ply", "metadata.json"};
		if (meta.contains("sherd"))
			for (const char *f : {"profile.svg", "profile.png"})
				meta["files"].push_back(f);
		/* A fragment's faces (metadata "faces", "interior", "thickness"). */
		if (meta.contains("thickness"))
			meta["files"].push_back("thickness.png");
		if (meta.contains("interior"))
			for (const auto &f : meta["interior"]["files"])
				meta["files"].push_back(f);
		std::printf("%s\n", meta.dump(2).c_str());
	} else if (!a.quiet) {
		std::printf("unfolded %zu of %zu points (%d x %d sections, %.3f mm/px, %.0f dpi) into %s/\n"
			    "  unfolded.png relief.png relief16.png sections.png distortion.png developed.ply "
			    "metadata.json%s\n",
			    result.pointsKept, input.pointsInFile, result.rows, result.cols, raster.mmPerPx,
			    raster.dpi, a.out.c_str(), meta.contains("sherd") ? " profile.svg profile.png" : "");
		if (result.axis.fragment)
			std::printf("  a fragment of %.0f degrees: faces exterior %zu, interior %zu, break %zu points%s%s\n",
				    result.axis.arcDeg, result.exteriorPoints, result.interiorPoints, result.breakPoints,
				    meta.contains("thickness") ? "; thickness.png" : "",
				    meta.contains("interior")
					? " interior_unfolded.png interior_relief.png interior_relief16.png interior_developed.ply"
					: "");
	}
	return 0;
}

} // namespace

void addUnfoldCommand(CLI::App &app, int &exitCode)
{
	auto args = std::make_shared<UnfoldArgs>();
	CLI::App *cmd = app.add_subcommand("unfold", kUnfoldSummary);
	cmd->add_option("INPUT", args->input,
			"point cloud or mesh, in millimetres (or --units): PLY, PCD, XYZ/TXT, OBJ (a mesh is sampled on "
			"its faces)")
		->required();
	cmd->add_option("-o,--out", args->out, "output folder")->required();
	cmd->add_option("--rows", args->rows, "control grid sections along the guide (1..1000)")->capture_default_str();
	cmd->add_option("--cols", args->cols, "sections around (3..3600)")->capture_default_str();
	cmd->add_option("--guide", args->guide,
			"axis (round relics) | centerline (bent relics) | meridian (the paper's Fig. 18: the "
			"meridian's B-spline, sections orthogonal to it)")
		->check(CLI::IsMember({"axis", "centerline", "meridian"}))
		->capture_default_str();
	cmd->add_option("--relief", args->relief,
			"what relief.png and relief16.png show: smooth (distance to the smooth surface, no grid "
			"stripes) | patch (the paper's D to the flat patches)")
		->check(CLI::IsMember({"smooth", "patch"}))
		->capture_default_str();
	cmd->add_option("--mesh-density", args->meshDensity,
			"samples per mm^2 on a mesh's faces (default: one per vertex, 300,000 to 2,000,000 samples)");
	cmd->add_option("--split", args->split,
			"guide | meridian | auto (the meridian's when a quarter of the wall runs within 20 deg of flat)")
		->check(CLI::IsMember({"guide", "meridian", "auto"}))
		->capture_default_str();
	cmd->add_option("--rotate", args->rotate, "prime meridian angle in degrees, CCW seen from +Z")
		->capture_default_str();
	cmd->add_option("--filter", args->filter, "keep points with gamma = |D|/max|D| in LO:HI")
		->capture_default_str();
	cmd->add_option("--axis", args->axis, "auto | z | X,Y,Z,DX,DY,DZ")->capture_default_str();
	cmd->add_flag("--flip", args->flip,
		      "turn the relic over after the axis is found (a sherd is put rim up when its rim is found, else "
		      "the input's +Z is up)");
	cmd->add_option("--units", args->units,
			"mm | cm | m: the input's unit, scaled to millimetres as it is read (a cloud under 1 mm or "
			"over 5 m across is refused)")
		->check(CLI::IsMember({"mm", "cm", "m"}))
		->capture_default_str();
	cmd->add_option("--method", args->method, "paper | cylinder | cone")
		->check(CLI::IsMember({"paper", "cylinder", "cone"}))
		->capture_default_str();
	auto *mm = cmd->add_option("--mm-per-px", args->mmPerPx, "pixel size in mm (default: about 2048 px across)");
	auto *dpi = cmd->add_option("--dpi", args->dpi, "pixel density instead of --mm-per-px");
	mm->excludes(dpi);
	cmd->add_option("--eps", args->eps, "meridian half-width in mm (default: from the point spacing)");
	cmd->add_option("--threads", args->threads, "worker threads (default: all cores)");
	cmd->add_flag("--quiet", args->quiet, "no progress, no summary");
	cmd->add_flag("--json", args->json, "print a JSON summary on stdout");
	cmd->callback([args, &exitCode] {
		try {
			exitCode = runUnfold(*args);
		} catch (const std::exception &e) {
			exitCode = reportError({StatusCode::Internal, std::string("internal error: ") + e.what()});
		}
	});
}

} // namespace relicscan::station

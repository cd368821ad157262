#include "relicscan/unfold/unfold_outputs.h"

#include <algorithm>
#include <chrono>
#include <future>
#include <semaphore>

#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/atomic_dir.h"
#include "fragment_outputs.h"

namespace relicscan::unfold {

namespace {

nlohmann::json vec(const Eigen::Vector3d &v)
{
	return nlohmann::json::array({v.x(), v.y(), v.z()});
}

} // namespace

namespace {

/* The record's part of the metadata: "sherd" (the rim fields only with a rim) and "profile". */
void addProfileMetadata(nlohmann::json &m, const ProfileOutput &p)
{
	using nlohmann::json;
	const SherdRecord &rec = p.record;
	if (!rec.status.ok()) {
		m["profile"] = {{"error", rec.status.message()}};
		return;
	}
	json s = {{"arc_deg", rec.arcDeg},
		  {"fragment", rec.fragment},
		  {"height_mm", rec.heightMm},
		  {"faces", {{"exterior", rec.faceCounts[0]}, {"interior", rec.faceCounts[1]}, {"break", rec.faceCounts[2]}}},
		  {"points_used", rec.pointsUsed},
		  {"two_faces", rec.twoFaces}};
	if (rec.twoFaces)
		s["thickness_mm"] = {{"min", rec.thicknessMinMm}, {"median", rec.thicknessMedianMm}, {"max", rec.thicknessMaxMm}};
	if (rec.rim) {
		s["rim_diameter_mm"] = rec.rimDiameterMm;
		s["rim_diameter_sd_mm"] = rec.rimDiameterSdMm;
		s["rim_eve"] = rec.rimEve;
		s["rim_arc_deg"] = rec.rimArcDeg;
	}
	m["sherd"] = std::move(s);
	m["profile"] = {{"files", {"profile.svg", "profile.png"}},
			{"section_side", p.drawing.side == SectionSide::Left ? "left" : "right"},
			{"section_fill", p.drawing.fill == SectionFill::Solid ? "solid" : "hatched"},
			{"scale", "1:1, mm"},
			{"png_dpi", p.dpi},
			{"note", p.note}};
}

} // namespace

nlohmann::json unfoldMetadata(const UnfoldOptions &options, const UnfoldResult &r,
			      const RasterResult &raster, const OutputContext &context,
			      const ProfileOutput *profile)
{
	using nlohmann::json;
	json m;
	m["input"] = context.input;
	m["points_in"] = context.pointsIn;
	m["points_kept"] = r.pointsKept;
	if (context.meshSampled)
		m["mesh"] = {{"vertices", context.meshVertices},
			     {"triangles", context.meshTriangles},
			     {"area_mm2", context.meshAreaMm2},
			     {"samples_per_mm2", context.meshDensityPerMm2},
			     {"samples", context.pointsIn},
			     {"note", "the input is a mesh sampled uniformly by area on its faces: developed.ply's "
				      "index numbers the samples, not the mesh's vertices"}};
	m["index_refers_to"] = context.meshSampled ? "mesh samples" : "input points";
	m["rows"] = r.rows;
	m["cols"] = r.cols;
	m["guide"] = guideModeName(options.guide);
	m["split"] = splitModeName(r.split);
	m["split_asked"] = splitModeName(options.split);
	m["method"] = methodName(options.method);
	m["rotate_deg"] = options.rotateDeg;
	m["filter"] = json::array({options.filterLo, options.filterHi});
	m["eps"] = r.epsMm;
	m["axis"] = {{"mode", options.axis.mode == AxisMode::Auto     ? "auto"
			      : options.axis.mode == AxisMode::GivenZ ? "z"
								      : "given"},
		     {"origin", vec(r.axis.origin)},
		     {"direction", vec(r.axis.direction)},
		     {"quality", r.axis.quality},
		     {"inlier_share", r.axis.inlierShare},
		     {"scatter", r.axis.scatter}};
	/* A fragment's axis from its shape (auto) carries its uncertainty. */
	if (r.axis.fragment && options.axis.mode == AxisMode::Auto) {
		m["axis"]["sd_deg"] = r.axis.sdDeg;
		m["axis"]["sd_mm"] = r.axis.sdMm;
	}
	m["orientation"] = orientationName(r.orientation);
	if (profile)
		addProfileMetadata(m, *profile);
	m["mean_radius_mm"] = r.meanRadiusMm;
	m["point_spacing_mm"] = r.pointSpacingMm;
	m["meridian_points"] = r.meridianPoints;
	m["max_abs_d_mm"] = r.maxAbsD;
	m["gamma_dmax_mm"] = r.gammaDmaxMm;
	m["appendage_points"] = r.appendagePoints;
	m["base_points"] = r.basePoints;
	/* Flat ends inside the wall left out of the development (a recessed lid, an inner floor). */
	m["end_points"] = r.endPoints;
	m["end_levels_mm"] = r.endLevelsMm;
	if (!raster.base.empty())
		m["base_image"] = {{"file", "base.png"},
				   {"x0", raster.baseX0},
				   {"y0", raster.baseY0},
				   {"note", "seen along the axis from below: +x (right) towards the prime meridian, +y down"}};
	m["max_abs_relief_mm"] = r.maxAbsRelief;
	m["relief_source"] = reliefSourceName(raster.reliefSource);
	m["mm_per_px"] = raster.mmPerPx;
	m["dpi"] = raster.dpi;
	m["image"] = {{"width", raster.width}, {"height", raster.height}, {"x0", raster.x0}, {"y0", raster.y0}};
	m["relief16"] = {{"zero_value", raster.relief16Zero},
			 {"mm_per_unit", raster.relief16MmPerUnit},
			 {"no_data_value", 0}};
	m["relief_colour_scale_mm"] = raster.reliefScaleMm;
	const int stride = r.cols + 1;
	json cp = json::array(), dcp = json::array(), seamLeft = json::array();
	for (int i = 0; i <= r.rows; i++) {
		json row = json::array(), drow = json::array();
		for (int j = 0; j <= r.cols; j++) {
			row.push_back(vec(r.controlPoints[i * stride + j]));
			const Eigen::Vector2d &d = j <= r.seamColumn ? r.developedControlPoints[i * stride + j]
								    : r.developedControlPointsLeft[i * stride + j];
			drow.push_back(json::array({d.x(), d.y()}));
		}
		const Eigen::Vector2d &sl = r.developedControlPointsLeft[i * stride + r.seamColumn];
		seamLeft.push_back(json::array({sl.x(), sl.y()}));
		cp.push_back(std::move(row));
		dcp.push_back(std::move(drow));
	}
	m["control_points"] = std::move(cp);
	m["developed_control_points"] = std::move(dcp);
	m["seam_column"] = r.seamColumn;
	m["developed_seam_left"] = std::move(seamLeft);
	const auto &ds = r.distortionSummary;
	m["distortion"] = {{"row_max", ds.rowMax},
			   {"row_rms", ds.rowRms},
			   {"meridian_max", ds.meridianMax},
			   {"meridian_rms", ds.meridianRms},
			   {"note", "stretch = developed / surface length of each cell's mid-lines; rms of stretch - 1"}};
	json t = json::object();
	for (const auto &[k, v] : context.timingsMs)
		t[k] = v;
	for (const auto &[k, v] : r.timingsMs)
		t[k] = v;
	for (const auto &[k, v] : raster.timingsMs)
		t[k] = v;
	m["timings_ms"] = std::move(t);
	addFragmentMetadata(m, r, raster); // a fragment's faces, thickness and interior
	return m;
}

Status writeUnfoldOutputs(const std::filesystem::path &folder, const cloud::PointCloud &cloud,
			  const UnfoldOptions &options, const UnfoldResult &r, const RasterOptions &rasterOptions,
			  const OutputContext &context, nlohmann::json *summary, RasterResult *rasterOut)
{
	/* developed.ply: the kept points in the developed plane. */
	auto writeDeveloped = [&]() -> Status {
		using T = cloud::PlyColumn::Type;
		std::vector<uint32_t> identity;
		const uint32_t *index = context.sourceIndex ? context.sourceIndex->data() : nullptr;
		if (!index) {
			identity.resize(r.x.size());
			for (size_t k = 0; k < identity.size(); k++)
				identity[k] = static_cast<uint32_t>(k);
			index = identity.data();
		}
		std::vector<cloud::PlyColumn> columns = {{"x", T::Float, r.x.data(), 4},
							 {"y", T::Float, r.y.data(), 4},
							 {"z", T::Float, r.d.data(), 4},
							 {"gamma", T::Float, r.gamma.data(), 4}};
		if (r.relief.size() == r.x.size())
			columns.push_back({"relief", T::Float, r.relief.data(), 4});
		columns.push_back({"index", T::UInt, index, 4});
		if (cloud.hasColors())
			cloud::addColourColumns(columns, cloud.colors);
		Status s = cloud::writePlyColumns(folder / "developed.ply", r.x.size(), columns, r.kept.data(), FileSync::Staged);
		return s.ok() ? fsyncPath(folder / "developed.ply") : s;
	};
	/* The files are independent: developed.ply is written while the images are drawn, and each
	 * image is encoded as soon as it is finished (the two cores share the work). */
	FragmentOutputs fragment; // a fragment's interior (read by the jobs: declared before them)
	std::vector<std::future<Status>> jobs;
	/* With one thread (--threads 1) the files are written one after the other at the end. */
	const std::launch policy = cv::getNumThreads() > 1 ? std::launch::async : std::launch::deferred;
	jobs.push_back(std::async(policy, writeDeveloped));
	/* The pottery record and its drawing, alongside the images. */
	ProfileOutput profile;
	jobs.push_back(std::async(policy, [&]() -> Status {
		RecordOptions ro;
		ro.meridianDeg = options.rotateDeg;
		/* A whole vessel's section is drawn from the points within a few degrees of its
		 * meridian: 15,000 of them draw it as well as 50,000 and cost a third. A fragment's
		 * faces are the unfolding's own. */
		if (!r.axis.fragment)
			ro.maxPoints = 15000;
		const std::vector<uint8_t> *faces = r.face.size() == cloud.size() ? &r.face : nullptr;
		profile.record = recordSherd(cloud, r.axis, faces, r.part.size() == cloud.size() ? &r.part : nullptr, ro);
		if (!profile.record.status.ok())
			return {};
		const ProfileDrawing drawing = drawProfile(profile.record, profile.drawing);
		if (!drawing.status.ok()) {
			profile.record.status = drawing.status;
			return {};
		}
		profile.dpi = drawing.dpi;
		profile.note = drawing.note;
		Status s = writeFileAtomic(folder / "profile.svg", drawing.svg, FileSync::Staged);
		if (s.ok())
			s = writePng(folder / "profile.png", drawing.png, drawing.dpi, FileSync::Staged);
		return s.ok() ? fsyncPath(folder / "profile.png") : s;
	}));
	RasterOptions ro = rasterOptions;
	auto previous = rasterOptions.onImage;
	/* At most one encoder per core at a time: each holds its image's filtered rows (a copy as
	 * large as the image) and fresh memory is dear. */
	std::counting_semaphore<16> encoders(std::clamp(cv::getNumThreads(), 1, 16));
	ro.onImage = [&](const char *name, ImageView image, double dpi) {
		if (previous)
			previous(name, image, dpi);
		jobs.push_back(std::async(policy, [&folder, &encoders, name = std::string(name), image, dpi] {
			encoders.acquire();
			Status s = writePng(folder / name, image, dpi, FileSync::Staged);
			encoders.release();
			/* Waiting for the disk holds no encoder back. */
			return s.ok() ? fsyncPath(folder / name) : s;
		}));
	};
	auto waitAll = [&jobs] {
		Status first;
		for (auto &j : jobs) {
			Status s = j.get();
			if (!s.ok() && first.ok())
				first = s;
		}
		return first;
	};
	RasterResult raster;
	try {
		raster = renderImages(cloud, r, ro);
		/* A fragment: thickness.png and the interior face's images and interior_developed.ply. */
		if (r.axis.fragment) {
			renderFragmentImages(cloud, r, ro, context, raster, fragment);
			if (r.interior)
				jobs.push_back(std::async(policy, [&] { return writeInteriorDeveloped(folder, r, fragment); }));
		}
	} catch (...) {
		/* The encoders read the images being unwound: let them finish first. */
		(void)waitAll();
		throw;
	}
	const auto tDrawn = std::chrono::steady_clock::now();
	Status first = waitAll();
	if (!raster.status.ok())
		return raster.status;
	if (!first.ok())
		return first;
	OutputContext ctx = context;
	/* What writing added after the images were drawn (the rest ran alongside). */
	ctx.timingsMs["write"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - tDrawn).count();
	nlohmann::json meta = unfoldMetadata(options, r, raster, ctx, &profile);
	Status s = writeFileAtomic(folder / "metadata.json", meta.dump(2) + "\n", FileSync::Staged);
	if (summary)
		*summary = std::move(meta);
	if (rasterOut)
		*rasterOut = std::move(raster);
	return s;
}

Status unfoldToFolder(const cloud::PointCloud &cloud, const std::vector<uint32_t> &sourceIndex,
		      const UnfoldOptions &options, const std::filesystem::path &folder,
		      nlohmann::json *summary, const RasterOptions &rasterOptions, const std::string &inputName)
{
	UnfoldResult result = unfoldCloud(cloud, options);
	if (!result.status.ok())
		return result.status;
	OutputContext ctx;
	ctx.input = inputName;
	ctx.pointsIn = cloud.size();
	ctx.sourceIndex = sourceIndex.size() == cloud.size() ? &sourceIndex : nullptr;
	return writeUnfoldOutputs(folder, cloud, options, result, rasterOptions, ctx, summary);
}

} // namespace relicscan::unfold

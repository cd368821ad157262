#include "fragment_outputs.h"

#include <string>

#include <nlohmann/json.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/atomic_dir.h"

namespace relicscan::unfold
{

void renderFragmentImages(const cloud::PointCloud &cloud, const UnfoldResult &r,
    const RasterOptions &options, const OutputContext &context, RasterResult &raster,
    FragmentOutputs &keep)
{
	if (!r.axis.fragment || !raster.status.ok())
		return;
	raster.thickness = renderThickness(r, raster);
	if (options.onImage && !raster.thickness.image.empty())
		options.onImage("thickness.png", raster.thickness.image, raster.dpi);
	if (!r.interior || r.interiorIndex.size() != r.interior->x.size())
		return;
	keep.inner.points.reserve(r.interiorIndex.size());
	keep.index.reserve(r.interiorIndex.size());
	for (uint32_t i : r.interiorIndex) {
		keep.inner.points.push_back(cloud.points[i]);
		if (cloud.hasColors())
			keep.inner.colors.push_back(cloud.colors[i]);
		keep.index.push_back(context.sourceIndex ? (*context.sourceIndex)[i] : i);
	}
	/* The exterior's pixel size; the images of the development only (no grid, no base). */
	RasterOptions io = options;
	io.mmPerPx = raster.mmPerPx;
	io.dpi = 0.0;
	io.sections = io.distortion = io.base = false;
	io.onImage = [&options](const char *name, ImageView image, double dpi) {
		if (options.onImage)
			options.onImage(("interior_" + std::string(name)).c_str(), image, dpi);
	};
	raster.interior = std::make_shared<RasterResult>(renderImages(keep.inner, *r.interior, io));
}

Status writeInteriorDeveloped(
    const std::filesystem::path &folder, const UnfoldResult &result, const FragmentOutputs &keep)
{
	if (!result.interior)
		return {};
	const UnfoldResult &r = *result.interior;
	using T = cloud::PlyColumn::Type;
	std::vector<cloud::PlyColumn> columns
	    = {{"x", T::Float, r.x.data(), 4}, {"y", T::Float, r.y.data(), 4},
		{"z", T::Float, r.d.data(), 4}, {"gamma", T::Float, r.gamma.data(), 4}};
	if (r.relief.size() == r.x.size())
		columns.push_back({"relief", T::Float, r.relief.data(), 4});
	columns.push_back({"index", T::UInt, keep.index.data(), 4});
	if (keep.inner.hasColors())
		cloud::addColourColumns(columns, keep.inner.colors);
	const std::filesystem::path file = folder / "interior_developed.ply";
	Status s
	    = cloud::writePlyColumns(file, r.x.size(), columns, r.kept.data(), FileSync::Staged);
	return s.ok() ? fsyncPath(file) : s;
}

void addFragmentMetadata(nlohmann::json &m, const UnfoldResult &r, const RasterResult &raster)
{
	using nlohmann::json;
	if (!r.axis.fragment)
		return;
	m["fragment"] = {{"arc_deg", r.axis.arcDeg}, {"middle_deg", r.fragmentMiddleDeg},
	    {"meridian_deg", r.meridianDeg},
	    {"note",
		"the cloud covers arc_deg about the axis: a sherd. The prime meridian runs through "
		"its middle (middle_deg, in the aligned frame from its +X), turned by rotate_deg; "
		"only "
		"the exterior face is in developed.ply and the images"}};
	m["faces"] = {{"exterior", r.exteriorPoints}, {"interior", r.interiorPoints},
	    {"break", r.breakPoints}};
	const ThicknessImage &t = raster.thickness;
	if (!t.image.empty())
		m["thickness"] = {{"file", "thickness.png"}, {"colour_lo_mm", t.loMm},
		    {"colour_hi_mm", t.hiMm}, {"min_mm", t.minMm}, {"median_mm", t.medianMm},
		    {"max_mm", t.maxMm}, {"pixels", t.pixels},
		    {"note",
			"the wall's thickness between the faces along the normal, on the "
			"exterior's "
			"development (same image grid as relief.png)"}};
	if (r.interior && raster.interior && raster.interior->status.ok()) {
		const UnfoldResult &u = *r.interior;
		const RasterResult &ir = *raster.interior;
		m["interior"] = {{"points_kept", u.pointsKept},
		    {"files",
			json::array({"interior_unfolded.png", "interior_relief.png",
			    "interior_relief16.png", "interior_developed.ply"})},
		    {"image",
			{{"width", ir.width}, {"height", ir.height}, {"x0", ir.x0}, {"y0", ir.y0}}},
		    {"mm_per_px", ir.mmPerPx},
		    {"relief16",
			{{"zero_value", ir.relief16Zero}, {"mm_per_unit", ir.relief16MmPerUnit},
			    {"no_data_value", 0}}},
		    {"relief_colour_scale_mm", ir.reliefScaleMm},
		    {"max_abs_relief_mm", u.maxAbsRelief},
		    {"note",
			"seen from inside the vessel: x mirrored against the exterior's, relief "
			"and D "
			"along the interior's outward normal (towards the axis)"}};
	}
}

} // namespace relicscan::unfold

#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/profile_drawing.h"
#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/sherd_record.h"
#include "relicscan/unfold/unfold.h"

namespace relicscan::unfold {

/* What the metadata says about where the cloud came from. */
struct OutputContext {
	std::string input;             // the input's path or name
	size_t pointsIn = 0;           // points in the input (before NaN/Inf were dropped)
	const std::vector<uint32_t> *sourceIndex = nullptr; // per cloud point, its index in the input
	std::map<std::string, double> timingsMs;            // earlier stages (reading, ...)
	/* The input was a mesh sampled on its faces: `index` numbers the samples. */
	bool meshSampled = false;
	size_t meshVertices = 0, meshTriangles = 0;
	double meshDensityPerMm2 = 0.0, meshAreaMm2 = 0.0;
};

/* The pottery record's files beside the development: profile.svg and profile.png. */
struct ProfileOutput {
	SherdRecord record;
	DrawingOptions drawing;
	double dpi = 0.0; // profile.png's
	std::string note;
};

/* The metadata.json document of an unfolding; profile (may be null) adds "sherd" and "profile". */
nlohmann::json unfoldMetadata(const UnfoldOptions &options, const UnfoldResult &result,
			      const RasterResult &raster, const OutputContext &context,
			      const ProfileOutput *profile = nullptr);

/* Renders the images and writes unfolded.png, relief.png, relief16.png, sections.png,
 * distortion.png, developed.ply, profile.svg and profile.png (the pottery drawing: a record that
 * cannot be made is said in the metadata, the other files are written) and metadata.json into a StagedDir's folder, whose commit()
 * fsyncs them and puts them in place (each file is only handed to the disk here:
 * FileSync::Staged). developed.ply is written while the images are drawn, each PNG as soon as
 * its image is finished. A fragment (UnfoldResult::axis.fragment) adds thickness.png (with both
 * faces) and the interior's interior_unfolded.png, interior_relief.png, interior_relief16.png and
 * interior_developed.ply (src/fragment_outputs.h). summary (may be null) receives the metadata document,
 * rasterOut (may be null) the images. */
Status writeUnfoldOutputs(const std::filesystem::path &folder, const cloud::PointCloud &cloud,
			  const UnfoldOptions &options, const UnfoldResult &result,
			  const RasterOptions &rasterOptions, const OutputContext &context,
			  nlohmann::json *summary = nullptr, RasterResult *rasterOut = nullptr);

/* Unfolds, renders and writes everything into a StagedDir's folder in one call. sourceIndex maps
 * cloud points to the input's (empty: the identity); summary (may be null) receives the metadata
 * document; inputName is what the metadata names as the input. */
Status unfoldToFolder(const cloud::PointCloud &cloud, const std::vector<uint32_t> &sourceIndex,
		      const UnfoldOptions &options, const std::filesystem::path &folder,
		      nlohmann::json *summary = nullptr, const RasterOptions &raster = {},
		      const std::string &inputName = "cloud.ply");

} // namespace relicscan::unfold

#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/image.h"

namespace relicscan::sl {

struct TriangulateOptions {
	bool useRows = false;        // ray-ray with decoded rows instead of the column plane
	double maxRayGapMm = 1.0;    // ray-ray: rays further apart than this are dropped
	float minConfidence = 0.0f;  // decode confidence below this is dropped
	double minDepthMm = 50.0;    // camera z range kept
	double maxDepthMm = 2000.0;
	int step = 1;                // use every step-th pixel in x and y
};

/* Points in the camera frame (mm), with colour and a quality (0..1) per point, and the camera
 * pixel index (y * width + x) each came from. */
struct TriangulateResult {
	Status status;
	cloud::PointCloud cloud;
	std::vector<float> quality;
	std::vector<uint32_t> pixel;
};

/* Triangulates decoded views of one camera-projector calibration. The undistorted camera ray of
 * every pixel is computed once, at construction. */
class Triangulator
{
public:
	explicit Triangulator(const Calibration &calibration);

	/* colour: the view's white frame, RGB or grey, camera size; may be null (grey 200). */
	TriangulateResult triangulate(const DecodeResult &decoded, const Image *colour,
				      const TriangulateOptions &options = {}) const;

	/* One camera pixel against one projector column (the column plane, projector distortion
	 * handled by iterating on the row the point projects to). Returns false if parallel. */
	bool columnPoint(const Eigen::Vector2d &cameraNormalized, double column, Eigen::Vector3d &point) const;

private:
	Calibration calib_;
	std::vector<Eigen::Vector2f> rays_; // undistorted normalised camera coordinates per pixel
};

} // namespace relicscan::sl

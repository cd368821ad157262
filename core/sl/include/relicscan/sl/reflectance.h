#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/sl/calibrate_camera.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/sl/image.h"
#include "relicscan/sl/triangulate.h"

namespace relicscan::sl
{

/*
 * A view's colour as the surface's reflectance, not the view's lighting (docs/structured_light.md,
 * "Colour"). The white frame minus the black frame is the projector's light reflected; the
 * projector's irradiance at the point, cos(theta_i) / d^2, is divided out with the point's normal
 * (from its neighbours on the camera's pixel grid) and the projector's centre (from the
 * calibration). The scale is one reference distance shared by all views, so a point gets the DN it
 * would have in the white frame facing the projector at that distance; the calibration's white
 * balance is applied last. Each point also gets a blending weight: frontal to the camera and to
 * the projector, well exposed, 0 when a channel of its white frame is clipped.
 */
struct ReflectanceOptions {
	/* The camera's response, as DecodeOptions::gamma: linear = 255 * (value / 255)^gamma. */
	double gamma = 1.0;
	/* The distance at which the irradiance counts as 1; 0: the projector's centre to the
	 * turntable axis point (referenceDistanceMm()). */
	double referenceDistanceMm = 0.0;
	/* The normal from the neighbours radiusPx triangulation steps away on the pixel grid
	 * (central differences, one-sided at holes). */
	int normalRadiusPx = 2;
	/* A neighbour farther than this many frontal pixel spacings is another surface (a depth
	 * edge). */
	double maxNeighbourSpacings = 4.0;
	/* Below this cos(theta_i) the irradiance is too uncertain to divide out: the point keeps
	 * the division at this angle and weight 0. */
	double minCosIncidence = 0.1;
	/* A white frame channel at or above this DN is clipped: weight 0. */
	int saturatedLevel = 250;
	/* The exposure quality rises linearly up to this signal (white - black, linear DN,
	 * luminance). */
	double goodSignalDn = 48.0;
};

/* The projector's centre in the camera frame (x_p = R x_c + T: -R^T T). */
Eigen::Vector3d projectorCentre(const Calibration &calibration);

/* The reference distance shared by all views: the projector's centre to the turntable axis point
 * (the middle of the working volume); without an axis, to the point of the camera's optical axis
 * nearest the projector's (where the two look). */
double referenceDistanceMm(const Calibration &calibration);

/* The projector's irradiance at a point p with unit normal n (camera frame) relative to a surface
 * facing the projector at the reference distance: cos(theta_i) * (reference / d)^2; cos(theta_i) is
 * written to *cosIncidence when given (negative: the point faces away). */
double projectorIrradiance(const Eigen::Vector3d &p, const Eigen::Vector3d &n,
    const Eigen::Vector3d &centre, double referenceMm, double *cosIncidence = nullptr);

/* The blending weight of one observation: cos(theta_view) * cos(theta_i) * quality, 0 when either
 * cosine is not positive. */
inline float blendWeight(double cosView, double cosIncidence, double quality)
{
	return cosView > 0.0 && cosIncidence > 0.0 && quality > 0.0
	    ? static_cast<float>(cosView * cosIncidence * quality)
	    : 0.0f;
}

/* Per point of a triangulated view (camera frame), its unit normal from the grid of its
 * neighbours' points (pixel indices from TriangulateResult::pixel; step: the triangulation's),
 * oriented towards the camera; zero where no two neighbours across were found. */
std::vector<Eigen::Vector3f> gridNormals(const TriangulateResult &view, const CameraModel &camera,
    int step, const ReflectanceOptions &options = {});

struct ReflectanceResult {
	Status status;
	std::vector<cloud::Rgb>
	    colour; // reflectance in the white frame's DN at the reference, balanced
	std::vector<float> weight; // blending weight
	std::vector<Eigen::Vector3f> normal; // camera frame, towards the camera (zero: none)
	std::vector<float> cosIncidence; // of the projector's light (0 without a normal)
	size_t withoutNormal = 0; // kept the white frame's colour, weight 0
	size_t clipped = 0; // a clipped white channel: weight 0
};

/* The reflectance of each point of a view. white and black: the view's white and black frames as
 * captured, RGB or grey, camera size. signalScale (HDR): per camera pixel, the factor that makes
 * its (white - black) the base exposure's, where a pixel's white and black come from another
 * bracket (empty: 1 everywhere). The exposure quality and the clipping are those of the frames
 * as captured. */
ReflectanceResult computeReflectance(const TriangulateResult &view, const Image &white,
    const Image &black, const Calibration &calibration, int step,
    const ReflectanceOptions &options = {}, const std::vector<float> &signalScale = {});

/* Puts a view's reflectance into its cloud: colours and colour weights (for VoxelMerger). */
void applyReflectance(TriangulateResult &view, const ReflectanceResult &reflectance);

struct WhiteBalanceResult {
	Status status;
	Eigen::Vector3d gain = Eigen::Vector3d::Ones(); // per channel; luminance-weighted mean 1
	Eigen::Vector3d white
	    = Eigen::Vector3d::Zero(); // the board's white squares, linear DN (white - black)
	size_t samples = 0;
};

/* The white balance from a calibration board: its white squares' (white - black) per channel,
 * sampled in the middle of each square between the found inner corners (the brighter of the
 * checker's two colours), clipped pixels left out. The gains make the white grey and keep its
 * luminance (0.299, 0.587, 0.114). */
WhiteBalanceResult measureWhiteBalance(const Image &white, const Image &black,
    const std::vector<Eigen::Vector2f> &corners, const BoardSpec &board,
    const ReflectanceOptions &options = {});

/* The gains of several boards' measurements (their whites summed); default gains when none. */
WhiteBalanceResult combineWhiteBalance(const std::vector<WhiteBalanceResult> &boards);

} // namespace relicscan::sl

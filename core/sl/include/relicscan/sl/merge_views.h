#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/sl/calibration.h"

namespace relicscan::sl {

/* One view's points in the camera frame and the turntable angle it was taken at. */
struct ViewCloud {
	cloud::PointCloud cloud;
	double turntableRad = 0.0;
};

struct MergeOptions {
	double plateMarginMm = 0.8;    // points lower than this (turntable frame) are the plate
	double maxRadiusMm = 150.0;    // farther from the axis: background
	double maxHeightMm = 400.0;
	double voxelMm = 0.25;         // 0: no downsampling (points of a voxel are averaged)
	bool icp = false;              // refine each view against the others (PCL ICP) ...
	double icpMaxCorrespondenceMm = 1.5;
	double icpMaxShiftMm = 1.0;    // ... and reject a refinement that moves a view more than this
	double icpMaxRotationDeg = 1.0;
	int outlierNeighbours = 16;    // statistical outlier removal (PCL), 0: none
	double outlierStddev = 2.0;
};

/* What ICP did to one view (turntable frame). */
struct IcpOutcome {
	enum class State { NotRun, Accepted, Rejected } state = State::NotRun;
	Pose correction;          // applied to the view: identity unless Accepted
	double shiftMm = 0.0;     // of ICP's transform, whether applied or not
	double rotationDeg = 0.0;
	bool converged = false;
};

struct MergeResult {
	Status status;
	cloud::PointCloud cloud; // turntable frame
	size_t inputPoints = 0, afterCrop = 0, afterVoxel = 0, afterOutliers = 0;
	int icpAccepted = 0, icpRejected = 0;
	std::vector<IcpOutcome> icp; // per view when options.icp (the first view is the reference: NotRun)
};

/* Turntable frame of a point seen at turntable angle a: Rz(-a) * turntableFromCamera * p. */
cloud::PointCloud toTurntableFrame(const cloud::PointCloud &cameraPoints, const Calibration &calibration,
				   double turntableRad);

/* Crops plate and background from a cloud in the turntable frame. */
cloud::PointCloud cropToRelic(const cloud::PointCloud &turntablePoints, const MergeOptions &options);

/* Averages the points (and colours) in each voxel of size voxelMm; colours by their colorWeights when
 * the cloud has them (VoxelMerger). */
cloud::PointCloud voxelDownsample(const cloud::PointCloud &cloud, double voxelMm);

/* Views (camera frame) -> one cloud in the turntable frame: rotate by the turntable angle about
 * the calibrated axis, crop, optional ICP, voxel downsampling, statistical outlier removal. */
MergeResult mergeViews(const std::vector<ViewCloud> &views, const Calibration &calibration,
		       const MergeOptions &options = {});
/* The same for views already in the turntable frame (cropped or not). */
MergeResult mergeTurntableViews(std::vector<cloud::PointCloud> views, const MergeOptions &options = {});

/*
 * The views folded into one voxel grid as they arrive (a scan folds each view on its worker
 * thread while the next is captured), so that after the last view only the averages and the
 * outlier removal are left. Folding views v0, v1, ... gives exactly what voxelDownsample of their
 * concatenation gives (the same sums in the same order, the voxels sorted by their key). One
 * caller at a time. When every folded cloud has colour weights (PointCloud::colorWeights: the
 * reflectance's blending weights), a voxel's colour is their weighted mean and averages() gives
 * each voxel the sum of its weights; a voxel whose weights sum to 0 (no point with a usable colour)
 * takes the weighted colour of the voxels within 2 voxels of it, the plain mean of its own when
 * none has weight. Otherwise colours are plain means, as before.
 */
class VoxelMerger
{
public:
	explicit VoxelMerger(double voxelMm);
	~VoxelMerger();
	VoxelMerger(VoxelMerger &&) noexcept;
	VoxelMerger &operator=(VoxelMerger &&) noexcept;

	/* Crops (options as for the merge) and folds one view (turntable frame). */
	void add(const cloud::PointCloud &turntablePoints, const MergeOptions &options);
	/* Folds points as they are (no crop, not counted as input): what voxelDownsample() does. */
	void fold(const cloud::PointCloud &points);
	size_t inputPoints() const;
	size_t croppedPoints() const;
	size_t voxels() const;
	/* The voxels' averages (voxelMm 0: the cropped points as they came). */
	cloud::PointCloud averages() const;

private:
	struct Impl;
	std::unique_ptr<Impl> impl_;
};

/* Statistical outlier removal (PCL; options.outlierNeighbours, outlierStddev; 0 neighbours:
 * none), colours kept with their points. */
cloud::PointCloud removeOutliers(cloud::PointCloud cloud, const MergeOptions &options);

/* The end of a merge whose views were folded: the averages, then the statistical outlier removal
 * of mergeTurntableViews (without ICP, which needs the views apart). */
MergeResult finishMerge(const VoxelMerger &merger, const MergeOptions &options = {});

} // namespace relicscan::sl

/* The faces of a fragment (issue 19): normals by PCL's estimation, and the exterior, interior
 * and break faces told apart about the true axis, on synthetic sherds with exact truth. */
#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/unfold/sherd_faces.h"
#include "sherd_cases.h"
#include "sherd_truth.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

using relicscan::test::bowlRadius;
using relicscan::test::FaceScore;
using relicscan::test::scoreFaces;

/* The jar sherd (sherd_cases.h): both faces 6 mm apart. */
cloud::SherdSpec jarSherd(unsigned seed)
{
	return relicscan::test::jarWallSherd(seed);
}

} // namespace

TEST(SherdFaces, EstimatedNormalsLieAlongTheTrueOnes)
{
	cloud::SherdSpec spec = jarSherd(3);
	spec.noiseMm = 0.0;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const auto normals = estimateNormals(s.cloud.points);
	ASSERT_EQ(normals.size(), s.cloud.size());
	/* On the exterior and interior faces more than 2 mm from the edges (where the neighbours
	 * reach over the edge), within 2 degrees. */
	size_t good = 0, faces = 0;
	const double halfArc = 0.5 * spec.arcDeg * M_PI / 180.0, margin = 2.0 / 70.0;
	for (size_t i = 0; i < normals.size(); i++) {
		if (s.face[i] == 2 || s.z[i] < spec.z0Mm + 2.0 || s.z[i] > spec.z1Mm - 2.0
		    || std::abs(s.theta[i]) > halfArc - margin)
			continue;
		faces++;
		good += std::abs(normals[i].dot(s.cloud.normals[i])) > std::cos(2.0 * M_PI / 180.0);
	}
	EXPECT_GT(double(good) / faces, 0.99);
	/* Unit length or zero. */
	for (const auto &n : normals)
		ASSERT_TRUE(n.norm() == 0.0f || std::abs(n.norm() - 1.0f) < 1e-4f);
}

TEST(SherdFaces, AJarWallSherdsFacesAreToldApartWithEstimatedNormals)
{
	const cloud::SyntheticSherd s = cloud::makeSherd(jarSherd(5));
	const FaceResult f = classifyFaces(
	    s.cloud.points, estimateNormals(s.cloud.points), s.axisPoint, s.axisDirection);
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	EXPECT_TRUE(f.twoFaces);
	EXPECT_NEAR(f.thicknessMm, 6.0, 0.6);
	const FaceScore sc = scoreFaces(s, f);
	EXPECT_GT(sc.exteriorRecall, 0.97);
	EXPECT_GT(sc.interiorRecall, 0.97);
	EXPECT_GT(sc.breakRecall, 0.6);
	EXPECT_LT(sc.wrongSide, 0.01);
	EXPECT_EQ(f.exterior + f.interior + f.breaks, s.cloud.size());
}

TEST(SherdFaces, UnorientedNormalsGiveTheSameFacesWhateverTheAxisSign)
{
	/* Where the wall stands, the interior is the side towards the axis: turning the axis over
	 * does not swap the faces. */
	const cloud::SyntheticSherd s = cloud::makeSherd(jarSherd(6));
	const auto normals = estimateNormals(s.cloud.points);
	const FaceResult up = classifyFaces(s.cloud.points, normals, s.axisPoint, s.axisDirection);
	const FaceResult down
	    = classifyFaces(s.cloud.points, normals, s.axisPoint, -s.axisDirection);
	size_t same = 0;
	for (size_t i = 0; i < s.cloud.size(); i++)
		same += up.face[i] == down.face[i];
	EXPECT_GT(double(same) / s.cloud.size(), 0.99);
}

TEST(SherdFaces, ABowlRimSherdAndAPlateFloorWithOrientedNormals)
{
	/* A bowl's rim sherd, its profile leaning out; and a plate's floor (flat: the interior is
	 * up). */
	cloud::SherdSpec bowl = jarSherd(7);
	bowl.radius = bowlRadius;
	bowl.z0Mm = 50;
	bowl.z1Mm = 80;
	bowl.arcDeg = 60;
	bowl.thicknessMm = 5;
	cloud::SherdSpec plate = jarSherd(8);
	plate.radius = [](double z) { return 30.0 + 40.0 * z; }; // 1.4 degrees off flat
	plate.z0Mm = 0;
	plate.z1Mm = 1.5;
	plate.arcDeg = 50;
	plate.thicknessMm = 7;
	for (const cloud::SherdSpec &spec : {bowl, plate}) {
		const cloud::SyntheticSherd s = cloud::makeSherd(spec);
		FaceOptions o;
		o.normalsOriented = true;
		const FaceResult f = classifyFaces(
		    s.cloud.points, s.cloud.normals, s.axisPoint, s.axisDirection, o);
		ASSERT_TRUE(f.status.ok());
		const FaceScore sc = scoreFaces(s, f);
		EXPECT_GT(sc.exteriorRecall, 0.97) << spec.thicknessMm;
		EXPECT_GT(sc.interiorRecall, 0.97) << spec.thicknessMm;
		EXPECT_LT(sc.wrongSide, 0.01) << spec.thicknessMm;
		EXPECT_NEAR(f.thicknessMm, spec.thicknessMm, 0.1 * spec.thicknessMm);
	}
}

TEST(SherdFaces, AnExteriorAloneIsOneFace)
{
	cloud::SherdSpec spec = jarSherd(9);
	spec.thicknessMm = 0.0;
	spec.relief
	    = [](double th, double z) { return 0.5 * std::sin(th * 20.0) * std::sin(z / 6.0); };
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const FaceResult f = classifyFaces(
	    s.cloud.points, estimateNormals(s.cloud.points), s.axisPoint, s.axisDirection);
	ASSERT_TRUE(f.status.ok());
	EXPECT_FALSE(f.twoFaces);
	EXPECT_EQ(f.interior, 0u);
	EXPECT_GT(double(f.exterior) / s.cloud.size(), 0.97);
}

TEST(SherdFaces, BadInputIsReported)
{
	const std::vector<Eigen::Vector3f> pts(10, Eigen::Vector3f::Zero());
	EXPECT_EQ(
	    classifyFaces(pts, {}, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()).status.code(),
	    StatusCode::InvalidArgument);
	FaceOptions o;
	o.neighbourhoodMm = 0;
	EXPECT_EQ(classifyFaces(pts, pts, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), o)
		      .status.code(),
	    StatusCode::InvalidArgument);
}

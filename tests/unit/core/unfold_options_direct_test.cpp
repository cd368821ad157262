/* alignedFrame: a rotation whose third row is the axis and whose first row is X made orthogonal
 * to it; validateOptions: every range's both ends accepted, one step beyond refused, the message
 * naming the option. */
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "relicscan/unfold/axis_estimation.h"
#include "relicscan/unfold/unfold.h"

using namespace relicscan;
using namespace relicscan::unfold;

TEST(AlignedFrameDirect, ThirdRowIsTheAxisFirstRowIsXMadeOrthogonal)
{
	for (const Eigen::Vector3d &dir :
	    {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, -3), Eigen::Vector3d(0.3, -0.4, 2.0),
		Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(1e-9, 2.0, -1.0),
		Eigen::Vector3d(5.0, 0.0, 0.0), Eigen::Vector3d(-1.0, 1e-8, 0.0)}) {
		SCOPED_TRACE(testing::Message() << dir.transpose());
		const Eigen::Matrix3d R = alignedFrame(dir);
		const Eigen::Vector3d z = dir.normalized();
		EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
		EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
		/* The axis maps to +Z. */
		EXPECT_LT((R * z - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
		EXPECT_LT((R.row(2).transpose() - z).norm(), 1e-12);
		/* X (or Y when X is along the axis) made orthogonal to the axis maps to +X. */
		Eigen::Vector3d x = Eigen::Vector3d::UnitX() - z.x() * z;
		if (x.norm() < 1e-6)
			x = Eigen::Vector3d::UnitY() - z.y() * z;
		EXPECT_LT((R * x.normalized() - Eigen::Vector3d::UnitX()).norm(), 1e-9);
	}
	/* Z itself: the identity; -Z: X kept, Y and Z turned over. */
	EXPECT_LT((alignedFrame({0, 0, 1}) - Eigen::Matrix3d::Identity()).norm(), 1e-15);
	EXPECT_LT(
	    (alignedFrame({0, 0, -1}) - Eigen::Vector3d(1, -1, -1).asDiagonal().toDenseMatrix())
		.norm(),
	    1e-15);
	/* Along X: the first row is Y. */
	const Eigen::Matrix3d ax = alignedFrame({2, 0, 0});
	EXPECT_LT((ax.row(0).transpose() - Eigen::Vector3d::UnitY()).norm(), 1e-15);
	EXPECT_LT((ax.row(2).transpose() - Eigen::Vector3d::UnitX()).norm(), 1e-15);
}

namespace
{
constexpr double kNan = std::numeric_limits<double>::quiet_NaN(),
		 kInf = std::numeric_limits<double>::infinity();
} // namespace

TEST(ValidateOptionsDirect, RangesEndsAcceptedBeyondRefusedByName)
{
	EXPECT_TRUE(validateOptions({}).ok());
	struct Case {
		const char *what;
		void (*set)(UnfoldOptions &);
		bool ok;
		const char *named; // in the message
	};
	const Case cases[] = {
	    {"rows 1", [](UnfoldOptions &o) { o.rows = 1; }, true, ""},
	    {"rows 1000", [](UnfoldOptions &o) { o.rows = 1000; }, true, ""},
	    {"rows 0", [](UnfoldOptions &o) { o.rows = 0; }, false, "rows"},
	    {"rows 1001", [](UnfoldOptions &o) { o.rows = 1001; }, false, "rows"},
	    {"cols 3", [](UnfoldOptions &o) { o.cols = 3; }, true, ""},
	    {"cols 3600", [](UnfoldOptions &o) { o.cols = 3600; }, true, ""},
	    {"cols 2", [](UnfoldOptions &o) { o.cols = 2; }, false, "cols"},
	    {"cols 3601", [](UnfoldOptions &o) { o.cols = 3601; }, false, "cols"},
	    {"filter 0:1", [](UnfoldOptions &o) { o.filterLo = 0.0, o.filterHi = 1.0; }, true, ""},
	    {"filter 0.4:0.4", [](UnfoldOptions &o) { o.filterLo = 0.4, o.filterHi = 0.4; }, true,
		""},
	    {"filter 0.5:0.4", [](UnfoldOptions &o) { o.filterLo = 0.5, o.filterHi = 0.4; }, false,
		"filter"},
	    {"filter -0.01:1", [](UnfoldOptions &o) { o.filterLo = -0.01; }, false, "filter"},
	    {"filter 0:1.01", [](UnfoldOptions &o) { o.filterHi = 1.01; }, false, "filter"},
	    {"filter nan:1", [](UnfoldOptions &o) { o.filterLo = kNan; }, false, "filter"},
	    {"filter 0:nan", [](UnfoldOptions &o) { o.filterHi = kNan; }, false, "filter"},
	    {"rotate -720", [](UnfoldOptions &o) { o.rotateDeg = -720.0; }, true, ""},
	    {"rotate nan", [](UnfoldOptions &o) { o.rotateDeg = kNan; }, false, "rotation"},
	    {"rotate inf", [](UnfoldOptions &o) { o.rotateDeg = kInf; }, false, "rotation"},
	    {"eps 0", [](UnfoldOptions &o) { o.epsMm = 0.0; }, true, ""},
	    {"eps 2.5", [](UnfoldOptions &o) { o.epsMm = 2.5; }, true, ""},
	    {"eps -0.1", [](UnfoldOptions &o) { o.epsMm = -0.1; }, false, "eps"},
	    {"eps inf", [](UnfoldOptions &o) { o.epsMm = kInf; }, false, "eps"},
	    {"eps nan", [](UnfoldOptions &o) { o.epsMm = kNan; }, false, "eps"},
	    {"fourier 0", [](UnfoldOptions &o) { o.fourierOrder = 0; }, true, ""},
	    {"fourier 16", [](UnfoldOptions &o) { o.fourierOrder = 16; }, true, ""},
	    {"fourier -1", [](UnfoldOptions &o) { o.fourierOrder = -1; }, false, "Fourier"},
	    {"fourier 17", [](UnfoldOptions &o) { o.fourierOrder = 17; }, false, "Fourier"},
	};
	for (const Case &c : cases) {
		UnfoldOptions o;
		c.set(o);
		const Status s = validateOptions(o);
		EXPECT_EQ(s.ok(), c.ok) << c.what << ": " << s.message();
		if (!c.ok) {
			EXPECT_EQ(s.code(), StatusCode::InvalidArgument) << c.what;
			EXPECT_NE(s.message().find(c.named), std::string::npos)
			    << c.what << ": " << s.message();
		}
	}
}

/* Each (name, mode) pair: the name gives the mode, and the mode the name back. */
template<typename Mode, size_t N, typename FromName, typename NameOf>
void expectNamesRoundTrip(const std::pair<const char *, Mode> (&pairs)[N], FromName fromName, NameOf nameOf)
{
	for (const auto &[name, mode] : pairs) {
		ASSERT_TRUE(fromName(name).has_value()) << name;
		EXPECT_EQ(*fromName(name), mode) << name;
		EXPECT_STREQ(nameOf(mode), name);
	}
}

/* The modes by name: each of the CLI's and the API's spellings gives its mode and back the same
 * name; a wrong case, a near miss or an empty name gives none. */
TEST(ModeNamesDirect, EachNameGivesItsModeOtherNamesNone)
{
	const std::pair<const char *, GuideMode> guides[] = {
	    {"axis", GuideMode::Axis}, {"centerline", GuideMode::Centerline}, {"meridian", GuideMode::Meridian}};
	expectNamesRoundTrip(guides, guideModeFromName, guideModeName);
	const std::pair<const char *, SplitMode> splits[] = {
	    {"guide", SplitMode::Guide}, {"meridian", SplitMode::Meridian}, {"auto", SplitMode::Auto}};
	expectNamesRoundTrip(splits, splitModeFromName, splitModeName);
	const std::pair<const char *, Method> methods[] = {
	    {"paper", Method::Paper}, {"cylinder", Method::Cylinder}, {"cone", Method::Cone}};
	expectNamesRoundTrip(methods, methodFromName, methodName);
	for (const char *bad : {"", "Axis", "centreline", "axis ", "meridians", "cylinder\n"})
		EXPECT_FALSE(guideModeFromName(bad).has_value()) << '"' << bad << '"';
	for (const char *bad : {"", "Auto", "guides", "axis"})
		EXPECT_FALSE(splitModeFromName(bad).has_value()) << '"' << bad << '"';
	for (const char *bad : {"", "Paper", "cones", "meridian"})
		EXPECT_FALSE(methodFromName(bad).has_value()) << '"' << bad << '"';
}

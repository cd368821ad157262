#pragma once

#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "relicscan/common/status.h"
#include "relicscan/sl/image.h"

namespace relicscan::sl {

/* Frame orders:
 * - Relicscan: white, black, column Gray bits MSB first as (pattern, inverse) pairs, row bits
 *   likewise when rows are on, then the column phase-shift frames, then the row phase frames.
 * - OpenCvGrayCode: cv::structured_light::GrayCodePattern::generate()'s order (column bit pairs
 *   MSB first, then row bit pairs), followed by white and black, as captured in procam-kamino410.
 *   Always has rows, never phase shift. */
enum class PatternLayout { Relicscan, OpenCvGrayCode };

enum class FrameKind { White, Black, ColumnBit, RowBit, ColumnPhase, RowPhase };

struct FrameDesc {
	FrameKind kind = FrameKind::White;
	int index = 0;        // bit (0 = most significant) or phase step
	bool inverse = false; // for bits
};

struct PatternSetOptions {
	int projectorWidth = 1280;
	int projectorHeight = 720;
	PatternLayout layout = PatternLayout::Relicscan;
	bool rows = false;         // also code projector rows (calibration needs them)
	int phaseSteps = 4;        // N-step phase shift, 0 = Gray code only (Relicscan layout)
	int phasePeriodPx = 0;     // 0 = derived from the projector width (about width / 80, a power of 2, >= 8)
	double projectorGamma = 1.0; // the projector's display gamma, pre-compensated in phase frames
};

struct PatternSetResult;
PatternSetResult makePatternSet(const PatternSetOptions &options);

/* The description of a pattern sequence that capture (what to show) and decoding (what each frame
 * means) share. Serialisable to JSON. */
class PatternSet
{
public:
	const PatternSetOptions &options() const { return options_; }
	int projectorWidth() const { return options_.projectorWidth; }
	int projectorHeight() const { return options_.projectorHeight; }
	int columnBits() const { return columnBits_; }
	int rowBits() const { return rowBits_; }
	bool hasRows() const { return rowBits_ > 0; }
	int phaseSteps() const { return phaseSteps_; }
	int phasePeriodPx() const { return phasePeriod_; }

	int frameCount() const { return static_cast<int>(frames_.size()); }
	const FrameDesc &frame(int i) const { return frames_[i]; }
	/* Index of a frame in the sequence, -1 if the set has none such. */
	int indexOf(FrameKind kind, int index = 0, bool inverse = false) const;

	/* The projector image of frame i (grey, projectorWidth x projectorHeight). */
	Image render(int i) const;

	nlohmann::json toJson() const;

private:
	friend PatternSetResult makePatternSet(const PatternSetOptions &options);
	PatternSetOptions options_;
	int columnBits_ = 0;
	int rowBits_ = 0;
	int phaseSteps_ = 0;
	int phasePeriod_ = 0;
	std::vector<FrameDesc> frames_;
};

struct PatternSetResult {
	Status status;
	PatternSet set;
};

PatternSetResult makePatternSet(const PatternSetOptions &options);
PatternSetResult patternSetFromJson(const nlohmann::json &json);

/* Number of bits to Gray-code n values: ceil(log2(n)). */
int grayBitsFor(int n);

} // namespace relicscan::sl

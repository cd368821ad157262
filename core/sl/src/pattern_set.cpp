#include "relicscan/sl/pattern_set.h"

#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

namespace relicscan::sl {

int grayBitsFor(int n)
{
	int bits = 0;
	while ((1 << bits) < n)
		++bits;
	return bits;
}

PatternSetResult makePatternSet(const PatternSetOptions &options)
{
	PatternSetResult r;
	const PatternSetOptions &o = options;
	if (o.projectorWidth < 8 || o.projectorHeight < 8 || o.projectorWidth > 16384 ||
	    o.projectorHeight > 16384) {
		r.status = {StatusCode::InvalidArgument,
			    "projector size " + std::to_string(o.projectorWidth) + "x" +
				    std::to_string(o.projectorHeight) + " is out of range (8..16384)"};
		return r;
	}
	if (o.layout == PatternLayout::Relicscan && (o.phaseSteps == 1 || o.phaseSteps == 2 || o.phaseSteps < 0 ||
						     o.phaseSteps > 32)) {
		r.status = {StatusCode::InvalidArgument, "phase steps must be 0 or 3..32"};
		return r;
	}
	if (!(o.projectorGamma > 0.1 && o.projectorGamma < 10.0)) {
		r.status = {StatusCode::InvalidArgument, "projector gamma must be in (0.1, 10)"};
		return r;
	}
	PatternSet &s = r.set;
	s.options_ = o;
	s.columnBits_ = grayBitsFor(o.projectorWidth);
	const bool rows = o.layout == PatternLayout::OpenCvGrayCode || o.rows;
	s.options_.rows = rows;
	s.rowBits_ = rows ? grayBitsFor(o.projectorHeight) : 0;
	if (o.layout == PatternLayout::Relicscan && o.phaseSteps > 0) {
		s.phaseSteps_ = o.phaseSteps;
		int period = o.phasePeriodPx;
		if (period <= 0) {
			period = 8;
			while (period * 2 * 80 <= o.projectorWidth)
				period *= 2;
		}
		if (period < 4 || period > o.projectorWidth) {
			r.status = {StatusCode::InvalidArgument, "phase period must be in 4..projector width"};
			return r;
		}
		s.phasePeriod_ = period;
	} else {
		s.options_.phaseSteps = 0;
	}
	s.options_.phasePeriodPx = s.phasePeriod_;

	auto bits = [&](FrameKind kind, int n) {
		for (int k = 0; k < n; ++k) {
			s.frames_.push_back({kind, k, false});
			s.frames_.push_back({kind, k, true});
		}
	};
	if (o.layout == PatternLayout::Relicscan) {
		s.frames_.push_back({FrameKind::White, 0, false});
		s.frames_.push_back({FrameKind::Black, 0, false});
		bits(FrameKind::ColumnBit, s.columnBits_);
		bits(FrameKind::RowBit, s.rowBits_);
		for (int n = 0; n < s.phaseSteps_; ++n)
			s.frames_.push_back({FrameKind::ColumnPhase, n, false});
		if (rows)
			for (int n = 0; n < s.phaseSteps_; ++n)
				s.frames_.push_back({FrameKind::RowPhase, n, false});
	} else {
		bits(FrameKind::ColumnBit, s.columnBits_);
		bits(FrameKind::RowBit, s.rowBits_);
		s.frames_.push_back({FrameKind::White, 0, false});
		s.frames_.push_back({FrameKind::Black, 0, false});
	}
	return r;
}

int PatternSet::indexOf(FrameKind kind, int index, bool inverse) const
{
	for (size_t i = 0; i < frames_.size(); ++i) {
		const FrameDesc &f = frames_[i];
		if (f.kind == kind && f.index == index && f.inverse == inverse)
			return static_cast<int>(i);
	}
	return -1;
}

Image PatternSet::render(int i) const
{
	const int w = options_.projectorWidth, h = options_.projectorHeight;
	Image img(w, h, 1, 0);
	const FrameDesc &f = frames_[i];
	auto phaseValue = [&](int coord, int step) {
		const double lin = 0.5 + 0.5 * std::cos(2.0 * M_PI * coord / phasePeriod_ -
							2.0 * M_PI * step / phaseSteps_);
		return static_cast<uint8_t>(std::lround(255.0 * std::pow(lin, 1.0 / options_.projectorGamma)));
	};
	switch (f.kind) {
	case FrameKind::White:
		std::fill(img.data.begin(), img.data.end(), 255);
		break;
	case FrameKind::Black:
		break;
	case FrameKind::ColumnBit:
	case FrameKind::RowBit: {
		const bool col = f.kind == FrameKind::ColumnBit;
		const int nbits = col ? columnBits_ : rowBits_;
		const int shift = nbits - 1 - f.index;
		for (int y = 0; y < h; ++y) {
			uint8_t *row = img.row(y);
			for (int x = 0; x < w; ++x) {
				const int v = col ? x : y;
				const int g = (v ^ (v >> 1)) >> shift & 1;
				row[x] = (g ^ static_cast<int>(f.inverse)) ? 255 : 0;
			}
		}
		break;
	}
	case FrameKind::ColumnPhase: {
		std::vector<uint8_t> line(w);
		for (int x = 0; x < w; ++x)
			line[x] = phaseValue(x, f.index);
		for (int y = 0; y < h; ++y)
			std::copy(line.begin(), line.end(), img.row(y));
		break;
	}
	case FrameKind::RowPhase:
		for (int y = 0; y < h; ++y) {
			const uint8_t v = phaseValue(y, f.index);
			std::fill(img.row(y), img.row(y) + w, v);
		}
		break;
	}
	return img;
}

nlohmann::json PatternSet::toJson() const
{
	return {{"projector_width", options_.projectorWidth},
		{"projector_height", options_.projectorHeight},
		{"layout", options_.layout == PatternLayout::Relicscan ? "relicscan" : "opencv-graycode"},
		{"rows", rowBits_ > 0},
		{"column_bits", columnBits_},
		{"row_bits", rowBits_},
		{"phase_steps", phaseSteps_},
		{"phase_period_px", phasePeriod_},
		{"projector_gamma", options_.projectorGamma},
		{"frames", frameCount()}};
}

PatternSetResult patternSetFromJson(const nlohmann::json &json)
{
	PatternSetOptions o;
	try {
		o.projectorWidth = json.at("projector_width").get<int>();
		o.projectorHeight = json.at("projector_height").get<int>();
		const std::string layout = json.at("layout").get<std::string>();
		if (layout == "relicscan")
			o.layout = PatternLayout::Relicscan;
		else if (layout == "opencv-graycode")
			o.layout = PatternLayout::OpenCvGrayCode;
		else
			return {{StatusCode::BadInput, "unknown pattern layout '" + layout + "'"}, {}};
		o.rows = json.value("rows", false);
		o.phaseSteps = json.value("phase_steps", 0);
		o.phasePeriodPx = json.value("phase_period_px", 0);
		o.projectorGamma = json.value("projector_gamma", 1.0);
	} catch (const nlohmann::json::exception &e) {
		return {{StatusCode::BadInput, std::string("pattern set: ") + e.what()}, {}};
	}
	return makePatternSet(o);
}

} // namespace relicscan::sl

#include "relicscan/sl/decode.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

#include <opencv2/core.hpp>

namespace relicscan::sl {

namespace {

constexpr float kPi = 3.14159265358979323846f;

/* atan2 in [0, 2 pi), branch-free so that the compiler vectorises the loop that calls it inline
 * (max error about 1e-5 rad, i.e. 5e-5 column with a 32-pixel period). */
inline float atan2Positive(float y, float x)
{
	const float ax = std::fabs(x), ay = std::fabs(y);
	const float mx = std::max(ax, ay), mn = std::min(ax, ay);
	const float a = mn / (mx + 1e-30f);
	const float s = a * a;
	float r = a * (0.99997726f +
		       s * (-0.33262347f + s * (0.19354346f + s * (-0.11643287f + s * (0.05265332f + s * -0.01172120f)))));
	r = ay > ax ? 0.5f * kPi - r : r;
	r = x < 0.0f ? kPi - r : r;
	r = y < 0.0f ? 2.0f * kPi - r : r;
	return r;
}

struct Axis {
	int bits = 0;
	std::vector<const uint8_t *> pos, neg; // per bit, the image base pointers
	std::vector<const uint8_t *> phase;    // per phase step
	int limit = 0;                         // projector width or height
	float *out = nullptr;
};

struct RowScratch {
	std::vector<int16_t> contrast, minAbs;
	std::vector<uint16_t> code;
	std::vector<uint8_t> bin, state;
	std::vector<float> s, c, lw, lb;
	explicit RowScratch(int w)
		: contrast(w), minAbs(w), code(w), bin(w), state(w), s(w), c(w), lw(w), lb(w) {}
};

class Decoder
{
public:
	Decoder(const PatternSet &set, const std::vector<const Image *> &frames, const DecodeOptions &options,
		DecodeResult &result)
		: set_(set), options_(options), result_(result), width_(frames[0]->width)
	{
		auto base = [&](int i) { return i < 0 ? nullptr : frames[i]->data.data(); };
		white_ = base(set.indexOf(FrameKind::White));
		black_ = base(set.indexOf(FrameKind::Black));
		auto fill = [&](Axis &a, FrameKind bit, FrameKind phase, int bits, int limit, float *out) {
			a.bits = bits;
			a.limit = limit;
			a.out = out;
			for (int k = 0; k < bits; ++k) {
				a.pos.push_back(base(set.indexOf(bit, k, false)));
				a.neg.push_back(base(set.indexOf(bit, k, true)));
			}
			for (int n = 0; n < set.phaseSteps(); ++n)
				a.phase.push_back(base(set.indexOf(phase, n)));
		};
		fill(col_, FrameKind::ColumnBit, FrameKind::ColumnPhase, set.columnBits(), set.projectorWidth(),
		     result.column.data());
		if (set.hasRows())
			fill(row_, FrameKind::RowBit, FrameKind::RowPhase, set.rowBits(), set.projectorHeight(),
			     result.row.data());
		for (int v = 0; v < 256; ++v)
			lut_[v] = static_cast<float>(255.0 * std::pow(v / 255.0, options.gamma));
		linear_ = std::fabs(options.gamma - 1.0) < 1e-9;
		const int n = set.phaseSteps();
		for (int k = 0; k < n; ++k) {
			cos_[k] = static_cast<float>(std::cos(2.0 * M_PI * k / n));
			sin_[k] = static_cast<float>(std::sin(2.0 * M_PI * k / n));
		}
	}

	void rows(int y0, int y1) const
	{
		RowScratch sc(width_);
		for (int y = y0; y < y1; ++y)
			row(y, sc);
	}

private:
	void row(int y, RowScratch &sc) const
	{
		const int w = width_;
		const size_t off = static_cast<size_t>(y) * w;
		const uint8_t *W = white_ + off, *B = black_ + off;
		int16_t *contrast = sc.contrast.data();
		uint8_t *state = sc.state.data();
		const int16_t minContrast = static_cast<int16_t>(options_.minContrast);
		const bool rejectSat = options_.rejectSaturated && set_.phaseSteps() > 0;
		for (int x = 0; x < w; ++x) {
			const int16_t c = static_cast<int16_t>(W[x] - B[x]);
			contrast[x] = c;
			uint8_t st = c < minContrast ? uint8_t(PixelState::Shadow) : uint8_t(PixelState::Valid);
			st = (rejectSat && W[x] == 255 && st == 0) ? uint8_t(PixelState::LowContrast) : st;
			state[x] = st;
		}
		if (set_.phaseSteps() > 0) {
			float *lw = sc.lw.data(), *lb = sc.lb.data();
			if (linear_) {
				for (int x = 0; x < w; ++x) {
					lw[x] = W[x];
					lb[x] = B[x];
				}
			} else {
				for (int x = 0; x < w; ++x) {
					lw[x] = lut_[W[x]];
					lb[x] = lut_[B[x]];
				}
			}
		}
		float *conf = result_.confidence.data() + off;
		for (int x = 0; x < w; ++x)
			conf[x] = 1.0f;
		axis(col_, off, sc);
		if (row_.bits > 0)
			axis(row_, off, sc);
		uint8_t *outState = result_.state.data() + off;
		const float nan = std::numeric_limits<float>::quiet_NaN();
		float *oc = result_.column.data() + off;
		float *orow = row_.bits > 0 ? result_.row.data() + off : nullptr;
		for (int x = 0; x < w; ++x) {
			outState[x] = state[x];
			oc[x] = state[x] ? nan : oc[x];
			conf[x] = state[x] ? 0.0f : conf[x];
		}
		if (orow)
			for (int x = 0; x < w; ++x)
				orow[x] = state[x] ? nan : orow[x];
	}

	void axis(const Axis &a, size_t off, RowScratch &sc) const
	{
		const int w = width_;
		uint16_t *code = sc.code.data();
		uint8_t *bin = sc.bin.data();
		int16_t *minAbs = sc.minAbs.data();
		const int16_t *contrast = sc.contrast.data();
		uint8_t *state = sc.state.data();
		float *conf = result_.confidence.data() + off;
		for (int x = 0; x < w; ++x) {
			code[x] = 0;
			bin[x] = 0;
			minAbs[x] = 255;
		}
		for (int k = 0; k < a.bits; ++k) {
			const uint8_t *P = a.pos[k] + off, *N = a.neg[k] + off;
			for (int x = 0; x < w; ++x) {
				const int16_t d = static_cast<int16_t>(int16_t(P[x]) - int16_t(N[x]));
				const uint8_t g = d > 0;
				bin[x] ^= g;
				code[x] = static_cast<uint16_t>((code[x] << 1) | bin[x]);
				const int16_t ad = d < 0 ? int16_t(-d) : d;
				minAbs[x] = std::min(minAbs[x], ad);
			}
		}
		float *out = a.out + off;
		const uint16_t limit = static_cast<uint16_t>(a.limit);
		if (a.phase.empty()) {
			const int16_t minBit = static_cast<int16_t>(options_.minBitDifference);
			const int16_t frac = static_cast<int16_t>(std::lround(options_.minBitFraction * 256.0));
			for (int x = 0; x < w; ++x) {
				uint8_t st = state[x];
				const int16_t thr = std::max<int16_t>(minBit, static_cast<int16_t>((contrast[x] * frac) >> 8));
				st = (st == 0 && minAbs[x] < thr) ? uint8_t(PixelState::Ambiguous) : st;
				st = (st == 0 && code[x] >= limit) ? uint8_t(PixelState::OutOfRange) : st;
				state[x] = st;
				out[x] = static_cast<float>(code[x]);
				const float cf = contrast[x] > 0 ? float(minAbs[x]) / float(contrast[x]) : 0.0f;
				conf[x] = std::min(conf[x], std::min(cf, 1.0f));
			}
			return;
		}
		/* Phase shift: S = sum I_n sin(d_n), C = sum I_n cos(d_n) give the phase within a period;
		 * the Gray code picks the period (the one nearest to it). */
		float *S = sc.s.data(), *C = sc.c.data();
		for (int x = 0; x < w; ++x) {
			S[x] = 0.0f;
			C[x] = 0.0f;
		}
		const int steps = static_cast<int>(a.phase.size());
		for (int n = 0; n < steps; ++n) {
			const uint8_t *I = a.phase[n] + off;
			const float cn = cos_[n], sn = sin_[n];
			if (linear_) {
				for (int x = 0; x < w; ++x) {
					const float v = I[x];
					S[x] += v * sn;
					C[x] += v * cn;
				}
			} else {
				for (int x = 0; x < w; ++x) {
					const float v = lut_[I[x]];
					S[x] += v * sn;
					C[x] += v * cn;
				}
			}
		}
		const float period = static_cast<float>(set_.phasePeriodPx());
		const float toCols = period / (2.0f * kPi);
		const float invPeriod = 1.0f / period;
		const float ampScale = 4.0f / steps; // 2 * (2 / N): amplitude relative to (white - black) / 2
		const float minMod = static_cast<float>(options_.minModulation);
		const float maxDisagree = 0.25f * period;
		const float hi = static_cast<float>(a.limit) - 0.5f;
		const float *lw = sc.lw.data(), *lb = sc.lb.data();
		for (int x = 0; x < w; ++x) {
			const float xp = atan2Positive(S[x], C[x]) * toCols;
			const float g = static_cast<float>(code[x]);
			const float k = std::nearbyint((g - xp) * invPeriod);
			const float u = xp + k * period;
			const float range = std::max(lw[x] - lb[x], 1.0f);
			const float mod = ampScale * std::sqrt(S[x] * S[x] + C[x] * C[x]) / range;
			uint8_t st = state[x];
			st = (st == 0 && mod < minMod) ? uint8_t(PixelState::LowContrast) : st;
			st = (st == 0 && std::fabs(u - g) > maxDisagree) ? uint8_t(PixelState::Ambiguous) : st;
			st = (st == 0 && (u < -0.5f || u > hi)) ? uint8_t(PixelState::OutOfRange) : st;
			state[x] = st;
			out[x] = u;
			conf[x] = std::min(conf[x], std::min(mod, 1.0f));
		}
	}

	const PatternSet &set_;
	const DecodeOptions &options_;
	DecodeResult &result_;
	int width_;
	const uint8_t *white_ = nullptr, *black_ = nullptr;
	Axis col_, row_;
	std::array<float, 256> lut_{};
	std::array<float, 32> cos_{}, sin_{};
	bool linear_ = true;
};

} // namespace

DecodeResult decode(const PatternSet &set, const std::vector<const Image *> &frames, const DecodeOptions &options)
{
	DecodeResult r;
	if (static_cast<int>(frames.size()) != set.frameCount()) {
		r.status = {StatusCode::InvalidArgument, "decode: " + std::to_string(frames.size()) +
								 " frames given, the pattern set has " +
								 std::to_string(set.frameCount())};
		return r;
	}
	if (frames.empty() || !frames[0] || frames[0]->empty()) {
		r.status = {StatusCode::InvalidArgument, "decode: no frames"};
		return r;
	}
	const int w = frames[0]->width, h = frames[0]->height;
	for (const Image *f : frames) {
		if (!f || f->width != w || f->height != h || f->channels != 1 ||
		    f->data.size() != static_cast<size_t>(w) * h) {
			r.status = {StatusCode::InvalidArgument, "decode: frames must be grey and of one size"};
			return r;
		}
	}
	if (!(options.gamma > 0.1 && options.gamma < 10.0)) {
		r.status = {StatusCode::InvalidArgument, "decode: gamma must be in (0.1, 10)"};
		return r;
	}
	r.width = w;
	r.height = h;
	const size_t n = static_cast<size_t>(w) * h;
	r.column.resize(n);
	if (set.hasRows())
		r.row.resize(n);
	r.confidence.resize(n);
	r.state.resize(n);
	Decoder decoder(set, frames, options, r);
	cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &range) { decoder.rows(range.start, range.end); },
			  std::max(1, h / 32));
	if (options.maxNeighbourJump > 0) {
		/* Depth edges: compare each valid pixel with its valid 4-neighbours (first pass into a
		 * separate mask, so that dropping one pixel does not change its neighbours' test). */
		std::vector<uint8_t> edge(n, 0);
		const float jump = static_cast<float>(options.maxNeighbourJump);
		auto mark = [&](const std::vector<float> &code) {
			cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &range) {
				for (int y = range.start; y < range.end; ++y) {
					const float *c = code.data() + static_cast<size_t>(y) * w;
					const float *up = y > 0 ? c - w : c;
					const float *dn = y + 1 < h ? c + w : c;
					uint8_t *e = edge.data() + static_cast<size_t>(y) * w;
					for (int x = 0; x < w; ++x) {
						/* NaN (invalid) neighbours compare false and do not mark. */
						const float v = c[x];
						const float l = c[x > 0 ? x - 1 : x], rr = c[x + 1 < w ? x + 1 : x];
						const bool j = std::fabs(v - l) > jump || std::fabs(v - rr) > jump ||
							       std::fabs(v - up[x]) > jump || std::fabs(v - dn[x]) > jump;
						e[x] |= static_cast<uint8_t>(j);
					}
				}
			});
		};
		mark(r.column);
		if (!r.row.empty())
			mark(r.row);
		/* Pixels beside a shadow (or beyond a silhouette) mix a lit and an unlit surface. */
		const uint8_t kShadow = static_cast<uint8_t>(PixelState::Shadow);
		cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &range) {
			for (int y = range.start; y < range.end; ++y) {
				const uint8_t *s = r.state.data() + static_cast<size_t>(y) * w;
				const uint8_t *up = y > 0 ? s - w : s;
				const uint8_t *dn = y + 1 < h ? s + w : s;
				uint8_t *e = edge.data() + static_cast<size_t>(y) * w;
				for (int x = 0; x < w; ++x) {
					const bool j = s[x > 0 ? x - 1 : x] == kShadow || s[x + 1 < w ? x + 1 : x] == kShadow ||
						       up[x] == kShadow || dn[x] == kShadow;
					e[x] |= static_cast<uint8_t>(j);
				}
			}
		});
		const float nan = std::numeric_limits<float>::quiet_NaN();
		for (size_t i = 0; i < n; ++i) {
			if (edge[i] && r.state[i] == 0) {
				r.state[i] = static_cast<uint8_t>(PixelState::Edge);
				r.column[i] = nan;
				if (!r.row.empty())
					r.row[i] = nan;
				r.confidence[i] = 0.0f;
			}
		}
	}
	r.validCount = static_cast<size_t>(std::count(r.state.begin(), r.state.end(), uint8_t(0)));
	return r;
}

DecodeResult decode(const PatternSet &set, const std::vector<Image> &frames, const DecodeOptions &options)
{
	std::vector<const Image *> ptrs;
	ptrs.reserve(frames.size());
	for (const Image &f : frames)
		ptrs.push_back(&f);
	return decode(set, ptrs, options);
}

} // namespace relicscan::sl

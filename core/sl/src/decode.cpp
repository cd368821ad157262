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

/* The per-row kernels: free functions over restrict pointers so that they vectorise, compiled
 * for AVX2 as well as the baseline on x86-64 (chosen at run time). */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define RELICSCAN_KERNEL __attribute__((noinline, target_clones("avx2", "default")))
#else
#define RELICSCAN_KERNEL __attribute__((noinline))
#endif

/* One Gray bit of one row: Gray -> binary (bin ^= bit), code = code * 2 + bin, and the weakest
 * |pattern - inverse| so far. */
RELICSCAN_KERNEL void accumulateBit(const uint8_t *__restrict P, const uint8_t *__restrict N, uint8_t *__restrict bin,
				    uint16_t *__restrict code, uint8_t *__restrict minAbs, int w)
{
	for (int x = 0; x < w; ++x) {
		const uint8_t p = P[x], n = N[x];
		const uint8_t g = p > n;
		const uint8_t ad = static_cast<uint8_t>(p > n ? p - n : n - p);
		bin[x] ^= g;
		code[x] = static_cast<uint16_t>((code[x] << 1) | bin[x]);
		minAbs[x] = std::min(minAbs[x], ad);
	}
}

/* white - black, and Shadow / LowContrast (white at or above saturated) per pixel of a row. */
RELICSCAN_KERNEL void rowContrast(const uint8_t *__restrict W, const uint8_t *__restrict B, int16_t *__restrict contrast,
				  uint8_t *__restrict state, int w, int16_t minContrast, int saturated)
{
	for (int x = 0; x < w; ++x) {
		const int16_t c = static_cast<int16_t>(int16_t(W[x]) - int16_t(B[x]));
		contrast[x] = c;
		uint8_t st = int(W[x]) >= saturated ? uint8_t(PixelState::LowContrast) : uint8_t(PixelState::Valid);
		st = c < minContrast ? uint8_t(PixelState::Shadow) : st;
		state[x] = st;
	}
}

RELICSCAN_KERNEL void toFloat(const uint8_t *__restrict in, float *__restrict out, int w)
{
	for (int x = 0; x < w; ++x)
		out[x] = in[x];
}

/* Copies a row's states out and blanks the invalid pixels' coordinates and confidence. */
RELICSCAN_KERNEL void finishRow(const uint8_t *__restrict state, uint8_t *__restrict outState, float *__restrict col,
				float *__restrict row, float *__restrict conf, int w)
{
	const float nan = std::numeric_limits<float>::quiet_NaN();
	for (int x = 0; x < w; ++x) {
		outState[x] = state[x];
		col[x] = state[x] ? nan : col[x];
		conf[x] = state[x] ? 0.0f : conf[x];
	}
	if (row)
		for (int x = 0; x < w; ++x)
			row[x] = state[x] ? nan : row[x];
}

/* S += I sin(d), C += I cos(d) over one row. */
RELICSCAN_KERNEL void accumulatePhase(const uint8_t *__restrict I, float *__restrict S, float *__restrict C,
					       int w, float sn, float cn)
{
	for (int x = 0; x < w; ++x) {
		const float v = I[x];
		S[x] += v * sn;
		C[x] += v * cn;
	}
}

/* Marks pixels beside a Shadow pixel (4-neighbourhood) of one row. */
RELICSCAN_KERNEL void markBesideShadow(const uint8_t *__restrict s, const uint8_t *__restrict up,
						const uint8_t *__restrict dn, uint8_t *__restrict e, int w, uint8_t shadow)
{
	e[0] |= static_cast<uint8_t>(s[1] == shadow || up[0] == shadow || dn[0] == shadow);
	for (int x = 1; x < w - 1; ++x)
		e[x] |= static_cast<uint8_t>((s[x - 1] == shadow) | (s[x + 1] == shadow) | (up[x] == shadow) |
					     (dn[x] == shadow));
	e[w - 1] |= static_cast<uint8_t>(s[w - 2] == shadow || up[w - 1] == shadow || dn[w - 1] == shadow);
}

/* Marks pixels whose code differs from a 4-neighbour's by more than jump (NaN compares false). */
RELICSCAN_KERNEL void markJumps(const float *__restrict c, const float *__restrict up,
					 const float *__restrict dn, uint8_t *__restrict e, int w, float jump)
{
	e[0] |= static_cast<uint8_t>(std::fabs(c[0] - c[1]) > jump || std::fabs(c[0] - up[0]) > jump ||
				     std::fabs(c[0] - dn[0]) > jump);
	for (int x = 1; x < w - 1; ++x) {
		const float v = c[x];
		e[x] |= static_cast<uint8_t>((std::fabs(v - c[x - 1]) > jump) | (std::fabs(v - c[x + 1]) > jump) |
					     (std::fabs(v - up[x]) > jump) | (std::fabs(v - dn[x]) > jump));
	}
	e[w - 1] |= static_cast<uint8_t>(std::fabs(c[w - 1] - c[w - 2]) > jump || std::fabs(c[w - 1] - up[w - 1]) > jump ||
					 std::fabs(c[w - 1] - dn[w - 1]) > jump);
}

/* Applies the edge mask to one row. */
RELICSCAN_KERNEL void applyEdges(const uint8_t *__restrict e, uint8_t *__restrict st, float *__restrict col,
					  float *__restrict row, float *__restrict conf, int w)
{
	const float nan = std::numeric_limits<float>::quiet_NaN();
	const uint8_t edge = static_cast<uint8_t>(PixelState::Edge);
	for (int x = 0; x < w; ++x) {
		const bool drop = e[x] && st[x] == 0;
		st[x] = drop ? edge : st[x];
		col[x] = drop ? nan : col[x];
		conf[x] = drop ? 0.0f : conf[x];
	}
	if (row)
		for (int x = 0; x < w; ++x)
			row[x] = st[x] == edge ? nan : row[x];
}

/* The phase of one row, unwrapped by the Gray code G: out = coordinate, S = modulation relative to
 * (white - black) / 2, C = |coordinate - Gray code|. A free function with restrict pointers so that
 * it vectorises. */
RELICSCAN_KERNEL void unwrapRow(float *__restrict S, float *__restrict C, const float *__restrict G, const float *__restrict lw,
	       const float *__restrict lb, float *__restrict out, int w, float toCols, float invPeriod,
	       float period, float ampScale)
{
	for (int x = 0; x < w; ++x) {
		const float xp = atan2Positive(S[x], C[x]) * toCols;
		const float g = G[x];
		/* round() without a library call: truncation of a positive number (codes < 16384). */
		const float k = static_cast<float>(static_cast<int>((g - xp) * invPeriod + 1024.5f) - 1024);
		const float u = xp + k * period;
		const float range = std::max(lw[x] - lb[x], 1.0f);
		out[x] = u;
		S[x] = ampScale * std::sqrt(S[x] * S[x] + C[x] * C[x]) / range;
		C[x] = std::fabs(u - g);
	}
}

struct Axis {
	int bits = 0;
	std::vector<const uint8_t *> pos, neg; // per bit, the image base pointers
	std::vector<const uint8_t *> phase;    // per phase step
	int limit = 0;                         // projector width or height
	float *out = nullptr;
};

struct RowScratch {
	std::vector<int16_t> contrast;
	std::vector<uint8_t> minAbs;
	std::vector<uint16_t> code;
	std::vector<uint8_t> bin, state;
	std::vector<float> s, c, c2, lw, lb;
	explicit RowScratch(int w)
		: contrast(w), minAbs(w), code(w), bin(w), state(w), s(w), c(w), c2(w), lw(w), lb(w) {}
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
		for (const Image *f : frames)
			all_.push_back(f->data.data());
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
		for (int y = y0; y < y1; ++y) {
			if (y + 1 < y1)
				prefetchRow(static_cast<size_t>(y + 1) * width_);
			row(y, sc);
		}
	}

private:
	/* A view has 30 to 60 frames: more streams than the hardware prefetcher follows, so the next
	 * row of every frame is asked for while this one is decoded. */
	void prefetchRow(size_t off) const
	{
		for (const uint8_t *base : all_)
			for (int x = 0; x < width_; x += 64)
				__builtin_prefetch(base + off + x);
	}

	void row(int y, RowScratch &sc) const
	{
		const int w = width_;
		const size_t off = static_cast<size_t>(y) * w;
		const uint8_t *W = white_ + off, *B = black_ + off;
		int16_t *contrast = sc.contrast.data();
		uint8_t *state = sc.state.data();
		const int16_t minContrast = static_cast<int16_t>(options_.minContrast);
		const bool rejectSat = options_.rejectSaturated && set_.phaseSteps() > 0;
		rowContrast(W, B, contrast, state, w, minContrast, rejectSat ? 255 : 256);
		if (set_.phaseSteps() > 0) {
			float *lw = sc.lw.data(), *lb = sc.lb.data();
			if (linear_) {
				toFloat(W, lw, w);
				toFloat(B, lb, w);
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
		finishRow(state, result_.state.data() + off, result_.column.data() + off,
			  row_.bits > 0 ? result_.row.data() + off : nullptr, conf, w);
	}

	void axis(const Axis &a, size_t off, RowScratch &sc) const
	{
		const int w = width_;
		uint16_t *__restrict code = sc.code.data();
		uint8_t *__restrict bin = sc.bin.data();
		uint8_t *__restrict minAbs = sc.minAbs.data();
		const int16_t *__restrict contrast = sc.contrast.data();
		uint8_t *__restrict state = sc.state.data();
		float *__restrict conf = result_.confidence.data() + off;
		for (int x = 0; x < w; ++x) {
			code[x] = 0;
			bin[x] = 0;
			minAbs[x] = 255;
		}
		for (int k = 0; k < a.bits; ++k)
			accumulateBit(a.pos[k] + off, a.neg[k] + off, bin, code, minAbs, w);
		float *__restrict out = a.out + off;
		const uint16_t limit = static_cast<uint16_t>(a.limit);
		if (a.phase.empty()) {
			const int16_t minBit = static_cast<int16_t>(options_.minBitDifference);
			const int16_t frac = static_cast<int16_t>(std::lround(options_.minBitFraction * 256.0));
			for (int x = 0; x < w; ++x) {
				const int16_t thr = std::max<int16_t>(minBit, static_cast<int16_t>((contrast[x] * frac) >> 8));
				uint8_t ns = code[x] >= limit ? uint8_t(PixelState::OutOfRange) : uint8_t(0);
				ns = minAbs[x] < thr ? uint8_t(PixelState::Ambiguous) : ns;
				state[x] = state[x] ? state[x] : ns;
				out[x] = static_cast<float>(code[x]);
				const float cf = contrast[x] > 0 ? float(minAbs[x]) / float(contrast[x]) : 0.0f;
				conf[x] = std::min(conf[x], std::min(cf, 1.0f));
			}
			return;
		}
		/* Phase shift: S = sum I_n sin(d_n), C = sum I_n cos(d_n) give the phase within a period;
		 * the Gray code picks the period (the one nearest to it). */
		float *__restrict S = sc.s.data();
		float *__restrict C = sc.c.data();
		for (int x = 0; x < w; ++x) {
			S[x] = 0.0f;
			C[x] = 0.0f;
		}
		const int steps = static_cast<int>(a.phase.size());
		for (int n = 0; n < steps; ++n) {
			const uint8_t *I = a.phase[n] + off;
			const float cn = cos_[n], sn = sin_[n];
			if (linear_) {
				accumulatePhase(I, S, C, w, sn, cn);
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
		const float *__restrict lw = sc.lw.data();
		const float *__restrict lb = sc.lb.data();
		/* Pure float loop: unwrapped coordinate into out, modulation over S. */
		float *__restrict G = sc.c2.data();
		for (int x = 0; x < w; ++x)
			G[x] = static_cast<float>(code[x]);
		unwrapRow(S, C, G, lw, lb, out, w, toCols, invPeriod, period, ampScale);
		for (int x = 0; x < w; ++x) {
			const float u = out[x], mod = S[x];
			const bool outside = (u < -0.5f) | (u > hi);
			uint8_t ns = outside ? uint8_t(PixelState::OutOfRange) : uint8_t(0);
			ns = C[x] > maxDisagree ? uint8_t(PixelState::Ambiguous) : ns;
			ns = mod < minMod ? uint8_t(PixelState::LowContrast) : ns;
			state[x] = state[x] ? state[x] : ns;
			conf[x] = std::min(conf[x], std::min(mod, 1.0f));
		}
	}

	const PatternSet &set_;
	const DecodeOptions &options_;
	DecodeResult &result_;
	int width_;
	const uint8_t *white_ = nullptr, *black_ = nullptr;
	std::vector<const uint8_t *> all_;
	Axis col_, row_;
	std::array<float, 256> lut_{};
	std::array<float, 32> cos_{}, sin_{};
	bool linear_ = true;
};

} // namespace

DecodeResult decode(const PatternSet &set, const std::vector<const Image *> &frames, const DecodeOptions &options)
{
	DecodeResult r;
	decodeInto(set, frames, options, r);
	return r;
}

void decodeInto(const PatternSet &set, const std::vector<const Image *> &frames, const DecodeOptions &options,
		DecodeResult &r)
{
	r.status = {};
	r.validCount = 0;
	if (static_cast<int>(frames.size()) != set.frameCount()) {
		r.status = {StatusCode::InvalidArgument, "decode: " + std::to_string(frames.size()) +
								 " frames given, the pattern set has " +
								 std::to_string(set.frameCount())};
		return;
	}
	if (frames.empty() || !frames[0] || frames[0]->empty()) {
		r.status = {StatusCode::InvalidArgument, "decode: no frames"};
		return;
	}
	const int w = frames[0]->width, h = frames[0]->height;
	for (const Image *f : frames) {
		if (!f || f->width != w || f->height != h || f->channels != 1 ||
		    f->data.size() != static_cast<size_t>(w) * h) {
			r.status = {StatusCode::InvalidArgument, "decode: frames must be grey and of one size"};
			return;
		}
	}
	if (!(options.gamma > 0.1 && options.gamma < 10.0)) {
		r.status = {StatusCode::InvalidArgument, "decode: gamma must be in (0.1, 10)"};
		return;
	}
	r.width = w;
	r.height = h;
	const size_t n = static_cast<size_t>(w) * h;
	/* Every element is written below: resize keeps an earlier result's memory. */
	r.column.resize(n);
	r.row.resize(set.hasRows() ? n : 0);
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
		const uint8_t kShadow = static_cast<uint8_t>(PixelState::Shadow);
		cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &range) {
			for (int y = range.start; y < range.end; ++y) {
				const size_t o = static_cast<size_t>(y) * w;
				const size_t ou = y > 0 ? o - w : o, od = y + 1 < h ? o + w : o;
				uint8_t *e = edge.data() + o;
				markJumps(r.column.data() + o, r.column.data() + ou, r.column.data() + od, e, w, jump);
				if (!r.row.empty())
					markJumps(r.row.data() + o, r.row.data() + ou, r.row.data() + od, e, w, jump);
				/* Pixels beside a shadow (or beyond a silhouette) mix a lit and an unlit surface. */
				markBesideShadow(r.state.data() + o, r.state.data() + ou, r.state.data() + od, e, w, kShadow);
			}
		});
		/* Second pass, so that dropping one pixel does not change its neighbours' test. */
		cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &range) {
			for (int y = range.start; y < range.end; ++y) {
				const size_t o = static_cast<size_t>(y) * w;
				applyEdges(edge.data() + o, r.state.data() + o, r.column.data() + o,
					   r.row.empty() ? nullptr : r.row.data() + o, r.confidence.data() + o, w);
			}
		});
	}
	r.validCount = static_cast<size_t>(std::count(r.state.begin(), r.state.end(), uint8_t(0)));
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

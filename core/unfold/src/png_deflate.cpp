#include "png_deflate.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <thread>

#include <libdeflate.h>

static_assert(std::endian::native == std::endian::little, "the bit writer and the match finder load words little-endian");

namespace relicscan::unfold {

namespace {

constexpr int kMaxBits = 15;        // deflate's longest literal/length and distance code
constexpr int kMaxCodeLengthBits = 7; // longest code of the code-length alphabet
constexpr size_t kMinMatch = 4;     // one 32-bit compare finds a match
constexpr size_t kMaxMatch = 258;
constexpr size_t kWindow = 32768;
constexpr size_t kStoredMax = 65535; // bytes in one stored block
constexpr int kLitLenSymbols = 286, kDistSymbols = 30;

constexpr std::array<uint16_t, 29> kLenBase = {3,  4,  5,  6,  7,  8,  9,  10, 11,  13,  15,  17,  19,  23, 27,
					      31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258};
constexpr std::array<uint8_t, 29> kLenExtra = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2,
					      2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0};
constexpr std::array<uint16_t, 30> kDistBase = {1,   2,   3,   4,   5,   7,    9,    13,   17,   25,
					       33,  49,  65,  97,  129, 193,  257,  385,  513,  769,
					       1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577};
constexpr std::array<uint8_t, 30> kDistExtra = {0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6,
					       6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13};
/* The order in which the code-length code's lengths are sent (RFC 1951, 3.2.7). */
constexpr std::array<uint8_t, 19> kCodeLengthOrder = {16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15};

/* Match length (3..258) -> its symbol's index (0..28) into kLenBase. */
struct LengthTable {
	std::array<uint8_t, kMaxMatch + 1> code{};
	LengthTable()
	{
		for (size_t c = 0; c + 1 < kLenBase.size(); c++)
			for (size_t len = kLenBase[c]; len < kLenBase[c] + (size_t(1) << kLenExtra[c]) && len <= kMaxMatch; len++)
				code[len] = static_cast<uint8_t>(c);
		code[kMaxMatch] = 28; // 258 has a symbol of its own (285, no extra bits)
	}
};
const LengthTable kLengths;

int distanceCode(size_t d)
{
	int c = 0;
	while (c + 1 < static_cast<int>(kDistBase.size()) && kDistBase[c + 1] <= d)
		c++;
	return c;
}

uint32_t load32(const uint8_t *p)
{
	uint32_t v;
	std::memcpy(&v, p, 4);
	return v;
}

uint64_t load64(const uint8_t *p)
{
	uint64_t v;
	std::memcpy(&v, p, 8);
	return v;
}

/* 0x80 in each byte of x that is zero, nothing elsewhere. */
uint64_t zeroBytes(uint64_t x)
{
	constexpr uint64_t k7f = 0x7f7f7f7f7f7f7f7full;
	return ~(((x & k7f) + k7f) | x | k7f);
}

/* How far a and b agree, knowing their first kMinMatch bytes do; at most max. */
size_t matchLength(const uint8_t *a, const uint8_t *b, size_t max)
{
	size_t n = kMinMatch;
	while (n + 8 <= max) {
		const uint64_t x = load64(a + n) ^ load64(b + n);
		if (x)
			return n + (std::countr_zero(x) >> 3);
		n += 8;
	}
	while (n < max && a[n] == b[n])
		n++;
	return n;
}

/* Deflate's bits, least significant first, through a 64-bit buffer that is emptied a whole
 * word at a time: out needs 8 bytes to spare past what is written. */
struct BitWriter {
	uint8_t *out;
	uint64_t bits = 0;
	int count = 0;

	/* n <= 56 - count; callers flush before each group of at most 48 bits. */
	void put(uint32_t value, int n)
	{
		bits |= uint64_t(value) << count;
		count += n;
	}
	void put64(uint64_t value, int n)
	{
		bits |= value << count;
		count += n;
	}
	void flush()
	{
		std::memcpy(out, &bits, 8);
		out += count >> 3;
		bits >>= count & ~7;
		count &= 7;
	}
	/* Pending bits out, padded with zeros to the byte. */
	void align()
	{
		flush();
		if (count > 0) {
			*out++ = static_cast<uint8_t>(bits);
			bits = 0;
			count = 0;
		}
	}
	void putBytes(const uint8_t *p, size_t n)
	{
		std::memcpy(out, p, n);
		out += n;
	}
};

uint16_t reverseBits(uint32_t code, int n)
{
	uint32_t r = 0;
	for (int i = 0; i < n; i++) {
		r = (r << 1) | (code & 1);
		code >>= 1;
	}
	return static_cast<uint16_t>(r);
}

/* Canonical codes (RFC 1951, 3.2.2) from lengths, bit-reversed for the writer. */
void canonicalCodes(const uint8_t *lengths, int n, uint16_t *codes)
{
	std::array<int, kMaxBits + 1> count{};
	for (int i = 0; i < n; i++)
		count[lengths[i]]++;
	count[0] = 0;
	std::array<uint32_t, kMaxBits + 2> next{};
	uint32_t code = 0;
	for (int bits = 1; bits <= kMaxBits; bits++) {
		code = (code + count[bits - 1]) << 1;
		next[bits] = code;
	}
	for (int i = 0; i < n; i++)
		codes[i] = lengths[i] ? reverseBits(next[lengths[i]]++, lengths[i]) : 0;
}

/* Moffat and Katajainen, "In-place calculation of minimum-redundancy codes" (1995): A holds n >= 2
 * frequencies in non-decreasing order and is left holding their code lengths. */
void minimumRedundancy(uint32_t *A, int n)
{
	int root = 0, leaf = 2, next;
	A[0] += A[1];
	for (next = 1; next < n - 1; next++) {
		if (leaf >= n || A[root] < A[leaf]) {
			A[next] = A[root];
			A[root++] = next;
		} else {
			A[next] = A[leaf++];
		}
		if (leaf >= n || (root < next && A[root] < A[leaf])) {
			A[next] += A[root];
			A[root++] = next;
		} else {
			A[next] += A[leaf++];
		}
	}
	A[n - 2] = 0;
	for (next = n - 3; next >= 0; next--)
		A[next] = A[A[next]] + 1;
	int avail = 1, used = 0, depth = 0;
	root = n - 2;
	next = n - 1;
	while (avail > 0) {
		while (root >= 0 && static_cast<int>(A[root]) == depth) {
			used++;
			root--;
		}
		while (avail > used) {
			A[next--] = depth;
			avail--;
		}
		avail = 2 * used;
		depth++;
		used = 0;
	}
}

/* Two codes at least in a tree, as zlib makes them: a block without matches still sends a
 * distance code, and some inflaters refuse a code of a single symbol. */
void atLeastTwoCodes(uint32_t *freq, int n)
{
	int used = static_cast<int>(std::count_if(freq, freq + n, [](uint32_t f) { return f != 0; }));
	for (int s = 0; s < n && used < 2; s++)
		if (!freq[s])
			freq[s] = 1, used++;
}

/* One piece's compressor: tokens of a block, their frequencies, then the block's bits. */
class PieceCompressor
{
public:
	PieceCompressor(const uint8_t *begin, const uint8_t *end, size_t bpp, size_t stride, size_t blockBytes, uint8_t *out)
		: begin_(begin), end_(end), blockBytes_(std::max<size_t>(blockBytes, 1024)), bw_{out}
	{
		distance_[0] = bpp;
		distance_[1] = stride <= kWindow ? stride : 0;
		for (int k = 0; k < 2; k++) {
			distCode_[k] = distanceCode(std::max<size_t>(distance_[k], 1));
			distExtraValue_[k] = static_cast<uint16_t>(std::max<size_t>(distance_[k], 1) - kDistBase[distCode_[k]]);
		}
		tokens_.reset(new uint16_t[blockBytes_ + kMaxMatch]);
	}

	/* Every block of the piece; the last one final when last, otherwise the piece ends with an
	 * empty stored block so that the next piece starts on a byte. Returns the end of the output. */
	uint8_t *run(bool last)
	{
		const uint8_t *p = begin_;
		while (p < end_) {
			const uint8_t *blockEnd = tokenize(p);
			writeBlock(p, blockEnd, last && blockEnd >= end_);
			p = blockEnd;
		}
		if (begin_ == end_ && last)
			writeStored(begin_, begin_, true);
		if (!last) {
			bw_.flush();
			bw_.put(0, 3); // BFINAL 0, BTYPE 00
			bw_.align();
			const uint8_t sync[4] = {0, 0, 0xff, 0xff};
			bw_.putBytes(sync, 4);
		}
		bw_.align();
		return bw_.out;
	}

	size_t blocks = 0, storedBlocks = 0;

private:
	/* Tokens from p for about blockBytes_ bytes (a match may run past): a literal as its byte, a
	 * match as 256 + (distance index << 8) + length - 3. Returns where the block ends. */
	const uint8_t *tokenize(const uint8_t *p)
	{
		litFreq_.fill(0);
		litFreqMore_.fill(0);
		distFreq_.fill(0);
		/* The count, the tokens and the tables as locals: a store through any of them may alias
		 * the input bytes (uint8_t), so members were stored back and bytes loaded again around
		 * every store. The fast path reads its five bytes once, before its stores. */
		uint16_t *const tokens = tokens_.get();
		uint32_t *const litFreq = litFreq_.data(), *const litFreqMore = litFreqMore_.data();
		uint32_t *const distFreq = distFreq_.data();
		size_t nTokens = 0;
		const uint8_t *stop = std::min(end_, p + blockBytes_);
		const size_t d0 = distance_[0], d1 = distance_[1];
		const uint8_t *const begin = begin_, *const end = end_;
		const uint8_t *from0 = begin + d0, *from1 = d1 ? begin + d1 : end;
		/* Where both distances reach back into the piece and 8 bytes can be read. */
		const uint8_t *fastFrom = std::max(from0, d1 ? from1 : from0);
		const uint8_t *fastTo = end - std::min<size_t>(end - begin, 8);
		while (p < stop) {
			if (p >= fastFrom && p < fastTo) {
				/* Five literals at once when no match of four starts at any of them: the
				 * bytes that equal theirs one distance back, as a mask, hold no four in a row. */
				const uint64_t here = load64(p);
				const uint64_t z0 = zeroBytes(here ^ load64(p - d0));
				const uint64_t z1 = d1 ? zeroBytes(here ^ load64(p - d1)) : 0;
				const uint64_t runs = (z0 & z0 >> 8 & z0 >> 16 & z0 >> 24) | (z1 & z1 >> 8 & z1 >> 16 & z1 >> 24);
				if ((runs & 0x8080808080ull) == 0) {
					/* Counted into four tables by turns: filtered rows repeat a few
					 * byte values, and each count of one table waited for the store
					 * of the one before it. */
					const uint32_t b0 = p[0], b1 = p[1], b2 = p[2], b3 = p[3], b4 = p[4];
					uint16_t *const tok = tokens + nTokens;
					tok[0] = static_cast<uint16_t>(b0);
					tok[1] = static_cast<uint16_t>(b1);
					tok[2] = static_cast<uint16_t>(b2);
					tok[3] = static_cast<uint16_t>(b3);
					tok[4] = static_cast<uint16_t>(b4);
					litFreq[b0]++;
					litFreqMore[b1]++;
					litFreqMore[256 + b2]++;
					litFreqMore[512 + b3]++;
					litFreq[b4]++;
					nTokens += 5;
					p += 5;
					continue;
				}
			}
			size_t best = 0;
			int which = 0;
			if (p + kMinMatch <= end) {
				const uint32_t here = load32(p);
				const size_t max = std::min<size_t>(kMaxMatch, end - p);
				if (p >= from0 && load32(p - d0) == here)
					best = matchLength(p, p - d0, max);
				if (p >= from1 && best < max && load32(p - d1) == here) {
					const size_t len = matchLength(p, p - d1, max);
					if (len > best) {
						best = len;
						which = 1;
					}
				}
			}
			if (best) {
				tokens[nTokens++] = static_cast<uint16_t>(256 + (which << 8) + best - 3);
				litFreq[257 + kLengths.code[best]]++;
				distFreq[distCode_[which]]++;
				p += best;
			} else {
				const uint8_t b = *p;
				tokens[nTokens++] = b;
				litFreq[b]++;
				p++;
			}
		}
		nTokens_ = nTokens;
		return p;
	}

	void writeStored(const uint8_t *p, const uint8_t *end, bool final)
	{
		do {
			const size_t n = std::min<size_t>(kStoredMax, end - p);
			const bool lastPart = p + n >= end;
			bw_.flush();
			bw_.put(final && lastPart ? 1 : 0, 3); // BTYPE 00
			bw_.align();
			const uint8_t len[4] = {static_cast<uint8_t>(n), static_cast<uint8_t>(n >> 8),
						static_cast<uint8_t>(~n), static_cast<uint8_t>(~n >> 8)};
			bw_.putBytes(len, 4);
			bw_.putBytes(p, n);
			p += n;
			storedBlocks++;
		} while (p < end);
	}

	void writeBlock(const uint8_t *rawBegin, const uint8_t *rawEnd, bool final)
	{
		for (int b = 0; b < 256; b++)
			litFreq_[b] += litFreqMore_[b] + litFreqMore_[256 + b] + litFreqMore_[512 + b];
		litFreq_[256] = 1; // end of block
		atLeastTwoCodes(litFreq_.data(), kLitLenSymbols);
		atLeastTwoCodes(distFreq_.data(), kDistSymbols);
		std::array<uint8_t, kLitLenSymbols> litLen;
		std::array<uint8_t, kDistSymbols> distLen;
		huffmanCodeLengths(litFreq_.data(), kLitLenSymbols, kMaxBits, litLen.data());
		huffmanCodeLengths(distFreq_.data(), kDistSymbols, kMaxBits, distLen.data());
		int nLit = kLitLenSymbols, nDist = kDistSymbols;
		while (nLit > 257 && litLen[nLit - 1] == 0)
			nLit--;
		while (nDist > 1 && distLen[nDist - 1] == 0)
			nDist--;

		/* The lengths of both codes as one run-length coded sequence (symbols 16, 17, 18). */
		std::array<uint8_t, kLitLenSymbols + kDistSymbols> all;
		std::copy_n(litLen.begin(), nLit, all.begin());
		std::copy_n(distLen.begin(), nDist, all.begin() + nLit);
		const int nAll = nLit + nDist;
		std::array<uint8_t, kLitLenSymbols + kDistSymbols> rle, rleExtra;
		int nRle = 0;
		std::array<uint32_t, 19> clFreq{};
		for (int i = 0; i < nAll;) {
			const uint8_t len = all[i];
			int run = 1;
			while (i + run < nAll && all[i + run] == len)
				run++;
			i += run;
			if (len == 0) {
				while (run >= 11) {
					const int r = std::min(run, 138);
					rle[nRle] = 18, rleExtra[nRle++] = static_cast<uint8_t>(r - 11), run -= r;
				}
				if (run >= 3)
					rle[nRle] = 17, rleExtra[nRle++] = static_cast<uint8_t>(run - 3), run = 0;
			} else {
				rle[nRle] = len, rleExtra[nRle++] = 0, run--;
				while (run >= 3) {
					const int r = std::min(run, 6);
					rle[nRle] = 16, rleExtra[nRle++] = static_cast<uint8_t>(r - 3), run -= r;
				}
			}
			for (; run > 0; run--)
				rle[nRle] = len, rleExtra[nRle++] = 0;
		}
		for (int i = 0; i < nRle; i++)
			clFreq[rle[i]]++;
		std::array<uint8_t, 19> clLen;
		huffmanCodeLengths(clFreq.data(), 19, kMaxCodeLengthBits, clLen.data());
		int nCl = 19;
		while (nCl > 4 && clLen[kCodeLengthOrder[nCl - 1]] == 0)
			nCl--;

		/* The block's exact size in bits both ways; stored when that is not larger. */
		uint64_t bits = 3 + 14 + 3 * nCl;
		for (int s = 0; s < 19; s++)
			bits += uint64_t(clFreq[s]) * clLen[s];
		bits += 2 * clFreq[16] + 3 * clFreq[17] + 7 * clFreq[18];
		for (int s = 0; s < kLitLenSymbols; s++)
			bits += uint64_t(litFreq_[s]) * (litLen[s] + (s > 256 ? kLenExtra[s - 257] : 0));
		for (int s = 0; s < kDistSymbols; s++)
			bits += uint64_t(distFreq_[s]) * (distLen[s] + kDistExtra[s]);
		const size_t raw = rawEnd - rawBegin;
		const uint64_t storedBits = 8 * (raw + 5 * ((raw + kStoredMax - 1) / kStoredMax)) + 7;
		if (bits >= storedBits) {
			writeStored(rawBegin, rawEnd, final);
			return;
		}
		blocks++;

		std::array<uint16_t, kLitLenSymbols> litCode;
		std::array<uint16_t, kDistSymbols> distCode;
		std::array<uint16_t, 19> clCode;
		canonicalCodes(litLen.data(), kLitLenSymbols, litCode.data());
		canonicalCodes(distLen.data(), kDistSymbols, distCode.data());
		canonicalCodes(clLen.data(), 19, clCode.data());
		bw_.flush();
		bw_.put(final ? 1 : 0, 1);
		bw_.put(2, 2); // dynamic Huffman codes
		bw_.put(nLit - 257, 5);
		bw_.put(nDist - 1, 5);
		bw_.put(nCl - 4, 4);
		for (int i = 0; i < nCl; i++) {
			bw_.flush();
			bw_.put(clLen[kCodeLengthOrder[i]], 3);
		}
		static constexpr std::array<uint8_t, 3> kRleExtraBits = {2, 3, 7};
		for (int i = 0; i < nRle; i++) {
			bw_.flush();
			bw_.put(clCode[rle[i]], clLen[rle[i]]);
			if (rle[i] >= 16)
				bw_.put(rleExtra[i], kRleExtraBits[rle[i] - 16]);
		}

		/* Every token's bits in one table: a literal's code, or a match's length code, its extra
		 * bits, the distance code and its extra bits (at most 15 + 5 + 15 + 13 bits). */
		std::array<uint64_t, 768> tokenBits;
		std::array<uint8_t, 768> tokenCount;
		for (int b = 0; b < 256; b++)
			tokenBits[b] = litCode[b], tokenCount[b] = litLen[b];
		for (int k = 0; k < 2; k++) {
			const int dc = distCode_[k];
			const uint64_t dBits = distCode[dc] | uint64_t(distExtraValue_[k]) << distLen[dc];
			const int dCount = distLen[dc] + kDistExtra[dc];
			for (size_t len = 3; len <= kMaxMatch; len++) {
				const int c = kLengths.code[len], sym = 257 + c;
				const int n = litLen[sym] + kLenExtra[c];
				const size_t t = 256 + (k << 8) + len - 3;
				tokenBits[t] = litCode[sym] | uint64_t(len - kLenBase[c]) << litLen[sym] | dBits << n;
				tokenCount[t] = static_cast<uint8_t>(n + dCount);
			}
		}
		/* The writer's state in a local copy: bytes stored through its uint8_t pointer may alias
		 * any object the compiler cannot see is distinct, so the member's bits, count and
		 * pointer (and the token count) were reloaded and stored back for every token. */
		BitWriter bw = bw_;
		const uint16_t *tokens = tokens_.get();
		const size_t nTokens = nTokens_;
		/* Up to three tokens at a time, as many as fit together behind the at most 7 bits left
		 * after a flush (three literals mostly do): their bits joined first, so that only one
		 * shift waits for the writer's count. */
		size_t t = 0;
		while (t + 2 < nTokens) {
			const uint16_t a = tokens[t], b = tokens[t + 1], c = tokens[t + 2];
			const int na = tokenCount[a], nab = na + tokenCount[b], nabc = nab + tokenCount[c];
			bw.flush();
			if (nabc <= 49) {
				bw.put64(tokenBits[a] | tokenBits[b] << na | tokenBits[c] << nab, nabc);
				t += 3;
			} else if (nab <= 49) {
				bw.put64(tokenBits[a] | tokenBits[b] << na, nab);
				t += 2;
			} else {
				bw.put64(tokenBits[a], na);
				t++;
			}
		}
		for (; t < nTokens; t++) {
			bw.flush();
			bw.put64(tokenBits[tokens[t]], tokenCount[tokens[t]]);
		}
		bw_ = bw;
		bw_.flush();
		bw_.put(litCode[256], litLen[256]);
	}

	const uint8_t *begin_, *end_;
	size_t blockBytes_;
	BitWriter bw_;
	std::array<size_t, 2> distance_{};
	std::array<int, 2> distCode_{};
	std::array<uint16_t, 2> distExtraValue_{};
	std::unique_ptr<uint16_t[]> tokens_;
	size_t nTokens_ = 0;
	std::array<uint32_t, kLitLenSymbols> litFreq_{};
	std::array<uint32_t, 768> litFreqMore_{}; // the fast path's three more tables of literals
	std::array<uint32_t, kDistSymbols> distFreq_{};
};

/* One row with PNG's Sub filter (each byte less the byte one pixel left, 16-bit samples big
 * endian first), behind its filter type byte. */
void subFilterRow(const uint8_t *__restrict row, uint8_t *__restrict out, size_t rowBytes, size_t bpp, bool sixteen)
{
	*out++ = 1;
	const size_t first = std::min(bpp, rowBytes);
	if (sixteen) {
		for (size_t i = 0; i + 1 < first; i += 2) {
			out[i] = row[i + 1];
			out[i + 1] = row[i];
		}
		for (size_t i = first; i + 1 < rowBytes; i += 2) {
			out[i] = static_cast<uint8_t>(row[i + 1] - row[i + 1 - bpp]);
			out[i + 1] = static_cast<uint8_t>(row[i] - row[i - bpp]);
		}
		return;
	}
	for (size_t i = 0; i < first; i++)
		out[i] = row[i];
	for (size_t i = first; i < rowBytes; i++)
		out[i] = static_cast<uint8_t>(row[i] - row[i - bpp]);
}

} // namespace

void huffmanCodeLengths(const uint32_t *freq, int n, int maxBits, uint8_t *lengths)
{
	std::array<std::pair<uint32_t, uint16_t>, 288> syms;
	int m = 0;
	for (int i = 0; i < n; i++) {
		lengths[i] = 0;
		if (freq[i])
			syms[m++] = {freq[i], static_cast<uint16_t>(i)};
	}
	if (m == 0)
		return;
	if (m == 1) {
		lengths[syms[0].second] = 1;
		return;
	}
	std::sort(syms.begin(), syms.begin() + m);
	std::array<uint32_t, 288> A;
	for (int i = 0; i < m; i++)
		A[i] = syms[i].first;
	minimumRedundancy(A.data(), m);
	/* Lengths counted, those over maxBits made maxBits, then codes moved down from the shorter
	 * lengths until the code is complete again (zlib's and miniz's way). */
	std::array<int, 289> count{};
	for (int i = 0; i < m; i++)
		count[std::min<uint32_t>(A[i], maxBits)]++;
	uint64_t total = 0;
	for (int len = maxBits; len > 0; len--)
		total += static_cast<uint64_t>(count[len]) << (maxBits - len);
	while (total != (uint64_t(1) << maxBits)) {
		count[maxBits]--;
		for (int len = maxBits - 1; len > 0; len--)
			if (count[len]) {
				count[len]--;
				count[len + 1] += 2;
				break;
			}
		total--;
	}
	/* The most frequent symbols (at the end) get the shortest codes. */
	int k = m - 1;
	for (int len = 1; len <= maxBits; len++)
		for (int c = count[len]; c > 0; c--)
			lengths[syms[k--].second] = static_cast<uint8_t>(len);
}

PngDeflateResult deflatePngRows(const ImageView &image, const PngDeflateOptions &options)
{
	PngDeflateResult res;
	if (image.empty() || image.width <= 0 || image.height <= 0)
		return res;
	const size_t bpp = static_cast<size_t>(image.channels) * (image.bits / 8);
	const size_t rowBytes = static_cast<size_t>(image.width) * bpp;
	const size_t stride = rowBytes + 1;
	const size_t height = static_cast<size_t>(image.height);
	const size_t pieces = std::clamp<size_t>(options.pieces, 1, height);
	std::unique_ptr<uint8_t[]> filtered(new uint8_t[stride * height]);
	res.parts.resize(pieces);
	std::vector<char> failed(pieces, 0);
	std::vector<size_t> blocks(pieces, 0), stored(pieces, 0);

	auto compressPiece = [&](size_t k) {
		const size_t y0 = height * k / pieces, y1 = height * (k + 1) / pieces;
		for (size_t y = y0; y < y1; y++)
			subFilterRow(image.data + y * rowBytes, filtered.get() + y * stride, rowBytes, bpp, image.bits == 16);
		const uint8_t *begin = filtered.get() + y0 * stride, *end = filtered.get() + y1 * stride;
		const size_t n = end - begin;
		const size_t blockBytes = std::max<size_t>(options.blockBytes, 1024);
		const size_t bound = n + 6 * (n / kStoredMax + n / blockBytes + 3) + 2 + 4 + 5 + 16;
		auto &part = res.parts[k];
		part.data.reset(new uint8_t[bound]);
		uint8_t *out = part.data.get();
		if (k == 0) {
			*out++ = 0x78; // deflate, 32 KiB window
			*out++ = 0x01; // fastest; (0x78 << 8 | 0x01) % 31 == 0
		}
		PieceCompressor compressor(begin, end, bpp, stride, blockBytes, out);
		out = compressor.run(k + 1 == pieces);
		part.size = out - part.data.get();
		blocks[k] = compressor.blocks;
		stored[k] = compressor.storedBlocks;
	};
	auto piece = [&](size_t k) {
		try {
			compressPiece(k);
		} catch (const std::bad_alloc &) {
			failed[k] = 1;
		}
	};

	std::vector<std::thread> threads;
	for (size_t k = 1; k < pieces; k++) {
		try {
			threads.emplace_back(piece, k);
		} catch (const std::system_error &) {
			piece(k); // no thread to be had: this one then
		}
	}
	piece(0);
	for (auto &t : threads)
		t.join();

	if (std::find(failed.begin(), failed.end(), 1) != failed.end())
		return {};
	/* One pass over all the rows (libdeflate's: 0.1 ms for 7 MB, no per-band sums to join). */
	const uint32_t a = libdeflate_adler32(1, filtered.get(), stride * height);
	auto &last = res.parts.back();
	const uint8_t trailer[4] = {static_cast<uint8_t>(a >> 24), static_cast<uint8_t>(a >> 16),
				    static_cast<uint8_t>(a >> 8), static_cast<uint8_t>(a)};
	std::memcpy(last.data.get() + last.size, trailer, 4);
	last.size += 4;
	for (size_t k = 0; k < pieces; k++) {
		res.size += res.parts[k].size;
		res.blocks += blocks[k];
		res.storedBlocks += stored[k];
	}
	return res;
}

} // namespace relicscan::unfold

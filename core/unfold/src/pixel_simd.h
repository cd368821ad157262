#pragma once

/* Helpers of the rasteriser's pixel loops (splat.cpp, raster.cpp) in OpenCV's universal
 * intrinsics: 16 pixels as four vectors of 32-bit lanes, and back to bytes. Each loop that uses
 * them has a pixel function beside it that computes the same bytes one pixel at a time (the
 * row's end, and machines without 128-bit vectors). */

#include <opencv2/core/hal/intrin.hpp>

namespace relicscan::unfold::simd
{

#if CV_SIMD128
/* Sixteen lanes of int32 (four vectors) to bytes, with saturation (as saturate_cast<uchar>). */
inline cv::v_uint8x16 packBytes(const cv::v_int32x4 *v)
{
	return cv::v_pack_u(cv::v_pack(v[0], v[1]), cv::v_pack(v[2], v[3]));
}

/* Sixteen lane masks (-1 or 0) to byte masks (0xff or 0). */
inline cv::v_uint8x16 packMasks(const cv::v_int32x4 *m)
{
	return cv::v_reinterpret_as_u8(cv::v_pack(cv::v_pack(m[0], m[1]), cv::v_pack(m[2], m[3])));
}

/* Byte masks 4j..4j+3 of sixteen (0xff or 0) widened to 32-bit lanes (-1 or 0). */
inline cv::v_int32x4 quarterMask(const cv::v_uint8x16 &mask, int j)
{
	cv::v_int16x8 lo, hi;
	cv::v_expand(cv::v_reinterpret_as_s8(mask), lo, hi);
	cv::v_int32x4 m0, m1;
	cv::v_expand(j < 2 ? lo : hi, m0, m1);
	return j % 2 ? m1 : m0;
}

/* Bytes 4j..4j+3 of sixteen as floats. */
inline cv::v_float32x4 quarterAsFloat(const cv::v_uint8x16 &b, int j)
{
	cv::v_uint16x8 lo, hi;
	cv::v_expand(b, lo, hi);
	cv::v_uint32x4 q0, q1;
	cv::v_expand(j < 2 ? lo : hi, q0, q1);
	return cv::v_cvt_f32(cv::v_reinterpret_as_s32(j % 2 ? q1 : q0));
}

/* std::clamp(t, lo, hi) lane by lane, NaN passed through as std::clamp does. */
inline cv::v_float32x4 clampLanes(
    const cv::v_float32x4 &t, const cv::v_float32x4 &lo, const cv::v_float32x4 &hi)
{
	return cv::v_select(t < lo, lo, cv::v_select(hi < t, hi, t));
}
#endif

} // namespace relicscan::unfold::simd

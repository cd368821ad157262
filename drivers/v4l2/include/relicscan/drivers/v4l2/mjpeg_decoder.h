#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "relicscan/drivers/image.h"

namespace relicscan::drivers {

/*
 * Decodes a JPEG (an MJPEG frame; tables missing from UVC frames are libjpeg-turbo's defaults)
 * into frame (Grey8 or Rgb8, its size already set: the JPEG must match it). 0 or -EBADMSG, with
 * libjpeg's message in *why when given. Only the warnings that mean missing or wrong data
 * (truncation, a bad entropy code, a lost restart marker) fail it; harmless ones ("extraneous
 * bytes before marker", an unknown JFIF revision) decode with 0 and their message in *why.
 */
int decodeJpeg(const uint8_t *data, size_t size, Frame &frame, std::string *why = nullptr);

} // namespace relicscan::drivers

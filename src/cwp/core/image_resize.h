#pragma once
// Area-average resizing of gray images: each output pixel is the mean of the
// source pixels it covers (fractional coverage weighted), the right filter for
// shrinking a camera frame to the learning resolution (no aliasing) and
// consistent with CameraIntrinsics::Scaled (pixel edges map to pixel edges).
#include "cwp/core/image.h"

namespace cwp {

/// Resizes `in` to width x height (both > 0) by area averaging (box filter);
/// enlarging falls back to the same weights (nearest-like). Throws cwp::Error on
/// an empty input or a non-positive size.
GrayImage ResizeArea(const GrayImage& in, int width, int height);

/// Enlarges `in` by an integer factor (>= 1) by pixel replication: exactly what
/// ResizeArea gives for that size, ten times faster. Throws cwp::Error on an
/// empty input or a factor < 1.
GrayImage UpscaleInteger(const GrayImage& in, int factor);

}  // namespace cwp

#pragma once
// A small SVG line plot (no plotting library on Debian fits a C++ CLI well; SVG
// is text, opens in any browser, and needs no dependency).
#include <string>

#include "cwp/core/dataset.h"

namespace cwp {

/// |x(t)| of every trajectory of `reference` (grey) and `candidate` (blue), log
/// scale on the vertical axis, time [s] on the horizontal one.
std::string NormPlotSvg(const Dataset& reference, const Dataset& candidate,
                        const std::string& title);

}  // namespace cwp

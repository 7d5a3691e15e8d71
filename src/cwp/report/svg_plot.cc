#include "cwp/report/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace cwp {

std::string NormPlotSvg(const Dataset& reference, const Dataset& candidate,
                        const std::string& title) {
  const double W = 800, H = 480, left = 70, right = 20, top = 40, bottom = 50;
  double t_max = 0, lo = 1e300, hi = 0;
  for (const Dataset* d : {&reference, &candidate})
    for (const auto& tr : d->trajectories)
      for (int i = 0; i < tr.size(); ++i) {
        const double r = tr.x.row(i).norm();
        t_max = std::max(t_max, tr.t(i) - tr.t(0));
        if (r > 0) lo = std::min(lo, r);
        hi = std::max(hi, r);
      }
  if (!(hi > 0)) hi = 1;
  lo = std::max(lo, hi * 1e-4);  // four decades are enough to see the decay
  const double l0 = std::floor(std::log10(lo)), l1 = std::ceil(std::log10(hi));
  auto X = [&](double t) { return left + (W - left - right) * t / std::max(t_max, 1e-12); };
  auto Y = [&](double r) {
    const double l = std::log10(std::max(r, std::pow(10.0, l0)));
    return top + (H - top - bottom) * (l1 - l) / std::max(l1 - l0, 1.0);
  };
  std::string s;
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" "
                "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%%\" "
                "height=\"100%%\" fill=\"white\"/>\n",
                W, H);
  s += buf;
  s += "<text x=\"" + std::to_string(int(W / 2)) +
       "\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">" + title + "</text>\n";
  for (double l = l0; l <= l1 + 1e-9; l += 1) {
    std::snprintf(
        buf, sizeof(buf),
        "<line x1=\"%.1f\" x2=\"%.1f\" y1=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/><text x=\"%.1f\" "
        "y=\"%.1f\" text-anchor=\"end\">1e%d</text>\n",
        left, W - right, Y(std::pow(10, l)), Y(std::pow(10, l)), left - 6, Y(std::pow(10, l)) + 4,
        int(l));
    s += buf;
  }
  for (int k = 0; k <= 5; ++k) {
    const double t = t_max * k / 5;
    std::snprintf(buf, sizeof(buf),
                  "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%.3g</text>\n", X(t),
                  H - bottom + 18, t);
    s += buf;
  }
  std::snprintf(
      buf, sizeof(buf),
      "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">t [s]</text><text x=\"16\" y=\"%.1f\" "
      "transform=\"rotate(-90 16 %.1f)\" text-anchor=\"middle\">|x|</text>\n",
      (W + left) / 2, H - 8, H / 2, H / 2);
  s += buf;
  auto draw = [&](const Dataset& d, const char* colour) {
    for (const auto& tr : d.trajectories) {
      s += "<polyline fill=\"none\" stroke-width=\"1\" stroke-opacity=\"0.6\" stroke=\"";
      s += colour;
      s += "\" points=\"";
      const int step = std::max(1, tr.size() / 400);
      for (int i = 0; i < tr.size(); i += step) {
        std::snprintf(buf, sizeof(buf), "%.1f,%.1f ", X(tr.t(i) - tr.t(0)), Y(tr.x.row(i).norm()));
        s += buf;
      }
      s += "\"/>\n";
    }
  };
  draw(reference, "#888888");
  draw(candidate, "#1f5fbf");
  s += "</svg>\n";
  return s;
}

}  // namespace cwp

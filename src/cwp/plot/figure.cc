#include "cwp/plot/figure.h"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"

namespace cwp {
namespace fs = std::filesystem;

Rgb PaletteColor(int i) {
  static const Rgb kColors[] = {{0.122, 0.467, 0.706}, {1.000, 0.498, 0.055}, {0.173, 0.627, 0.173},
                                {0.839, 0.153, 0.157}, {0.580, 0.404, 0.741}, {0.549, 0.337, 0.294},
                                {0.890, 0.467, 0.761}, {0.498, 0.498, 0.498}, {0.737, 0.741, 0.133},
                                {0.090, 0.745, 0.812}};
  return kColors[((i % 10) + 10) % 10];
}

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return ticks;
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  const long k0 = static_cast<long>(std::ceil(lo / step - 1e-9));
  const long k1 = static_cast<long>(std::floor(hi / step + 1e-9));
  for (long k = k0; k <= k1; ++k) {
    // k * step, rounded to the step's decimal so 0.6 prints and compares as 0.6.
    const double digits = std::pow(10.0, std::max(0.0, -std::floor(std::log10(step)) + 1));
    ticks.push_back(std::round(k * step * digits) / digits);
  }
  return ticks;
}

std::vector<double> LogTicks(double lo10, double hi10, int target) {
  std::vector<double> ticks;
  if (!(hi10 > lo10) || !std::isfinite(lo10) || !std::isfinite(hi10)) return ticks;
  const long d0 = static_cast<long>(std::ceil(lo10 - 1e-9));
  const long d1 = static_cast<long>(std::floor(hi10 + 1e-9));
  if (d1 - d0 + 1 >= 2) {
    const long count = d1 - d0 + 1, per = std::max(1, target);
    const long every = (count + per - 1) / per;  // ceil(count / target)
    for (long d = d0; d <= d1; ++d)
      if ((d - d0) % every == 0) ticks.push_back(std::pow(10.0, static_cast<double>(d)));
    return ticks;
  }
  for (const std::vector<double>& mantissas :
       {std::vector<double>{1, 2, 5}, std::vector<double>{1, 2, 3, 4, 5, 6, 7, 8, 9}}) {
    ticks.clear();
    for (long d = d0 - 1; d <= d1; ++d)
      for (double m : mantissas) {
        const double v = m * std::pow(10.0, static_cast<double>(d));
        const double l = std::log10(v);
        if (l >= lo10 - 1e-9 && l <= hi10 + 1e-9) ticks.push_back(v);
      }
    if (ticks.size() >= 2) break;
  }
  return ticks;
}

namespace {

std::string Format(double v) {
  char buf[32];
  if (v != 0 && (std::abs(v) >= 1e5 || std::abs(v) < 1e-3))
    std::snprintf(buf, sizeof(buf), "%.0e", v);
  else
    std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}

void SetColor(cairo_t* cr, const Rgb& c, double alpha = 1.0) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
}

void Text(cairo_t* cr, const std::string& s, double x, double y, double size, double align_x,
          double align_y, bool bold = false, bool vertical = false) {
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  cairo_save(cr);
  cairo_translate(cr, x, y);
  if (vertical) cairo_rotate(cr, -M_PI / 2);
  cairo_move_to(cr, -align_x * e.width - e.x_bearing, -align_y * e.height - e.y_bearing);
  cairo_show_text(cr, s.c_str());
  cairo_restore(cr);
}

struct Range {
  double lo = INFINITY, hi = -INFINITY;
  void Add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  void Finish() {
    if (!(hi >= lo)) lo = 0, hi = 1;
    if (hi - lo < 1e-12 * std::max(1.0, std::abs(hi))) lo -= 0.5, hi += 0.5;
    const double pad = 0.05 * (hi - lo);
    lo -= pad;
    hi += pad;
  }
};

// Where a panel's plot area is on the page [px] and the data ranges it shows (y
// in log10 units for a log axis).
struct PanelFrame {
  double px, py, pw, ph;
  Range rx, ry;
  bool log_y;
  double ty(double v) const { return log_y ? (v > 0 ? std::log10(v) : NAN) : v; }
  double X(double v) const { return px + (v - rx.lo) / (rx.hi - rx.lo) * pw; }
  double Y(double v) const { return py + ph - (v - ry.lo) / (ry.hi - ry.lo) * ph; }
};

// The plot area inside the panel's margins and the ranges of its lines and
// circles (or its limits), widened on the tighter axis for an equal aspect.
PanelFrame FramePanel(const PlotPanel& p, double x0, double y0, double w, double h) {
  const double left = 70, right = 16, top = p.title.empty() ? 14 : 34, bottom = 52;
  PanelFrame f{x0 + left, y0 + top, w - left - right, h - top - bottom, {}, {}, p.log_y};
  Range &rx = f.rx, &ry = f.ry;
  for (const auto& l : p.lines) {
    CWP_THROW_IF(l.x.size() != l.y.size(), "figure: line '", l.label, "' has ", l.x.size(),
                 " x and ", l.y.size(), " y values");
    for (size_t i = 0; i < l.x.size(); ++i)
      if (std::isfinite(l.x[i]) && std::isfinite(f.ty(l.y[i]))) {
        rx.Add(l.x[i]);
        ry.Add(f.ty(l.y[i]));
      }
  }
  for (const auto& c : p.circles) {
    rx.Add(c.cx - c.radius);
    rx.Add(c.cx + c.radius);
    ry.Add(c.cy - c.radius);
    ry.Add(c.cy + c.radius);
  }
  rx.Finish();
  ry.Finish();
  if (p.xlim) rx.lo = p.xlim->first, rx.hi = p.xlim->second;
  if (p.ylim) ry.lo = f.ty(p.ylim->first), ry.hi = f.ty(p.ylim->second);
  if (p.equal_aspect) {  // widen the tighter axis so units match
    const double sx = f.pw / (rx.hi - rx.lo), sy = f.ph / (ry.hi - ry.lo);
    if (sx > sy) {
      const double c = 0.5 * (rx.lo + rx.hi), half = 0.5 * f.pw / sy;
      rx.lo = c - half, rx.hi = c + half;
    } else {
      const double c = 0.5 * (ry.lo + ry.hi), half = 0.5 * f.ph / sx;
      ry.lo = c - half, ry.hi = c + half;
    }
  }
  return f;
}

// Frame, grid, ticks, title and axis labels.
void DrawAxes(cairo_t* cr, const PlotPanel& p, const PanelFrame& f, double x0, double y0,
              double h) {
  const double px = f.px, py = f.py, pw = f.pw, ph = f.ph;
  const Range &rx = f.rx, &ry = f.ry;
  const auto X = [&f](double v) { return f.X(v); };
  const auto Y = [&f](double v) { return f.Y(v); };
  cairo_set_line_width(cr, 1.0);
  for (double t : NiceTicks(rx.lo, rx.hi)) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, X(t), py);
    cairo_line_to(cr, X(t), py + ph);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    Text(cr, Format(t), X(t), py + ph + 6, 11, 0.5, 0.0);
  }
  // A log axis is drawn in log10 units; its ticks are labelled with the values.
  std::vector<double> y_ticks = NiceTicks(ry.lo, ry.hi);
  if (p.log_y) {
    y_ticks.clear();
    for (double v : LogTicks(ry.lo, ry.hi)) y_ticks.push_back(std::log10(v));
  }
  for (double t : y_ticks) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, px, Y(t));
    cairo_line_to(cr, px + pw, Y(t));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    Text(cr, p.log_y ? Format(std::pow(10.0, t)) : Format(t), px - 6, Y(t), 11, 1.0, 0.5);
  }
  cairo_set_source_rgb(cr, 0.3, 0.3, 0.3);
  cairo_rectangle(cr, px, py, pw, ph);
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  if (!p.title.empty()) Text(cr, p.title, px + pw / 2, y0 + 10, 14, 0.5, 0.0, true);
  if (!p.xlabel.empty()) Text(cr, p.xlabel, px + pw / 2, y0 + h - 8, 12, 0.5, 1.0);
  if (!p.ylabel.empty()) Text(cr, p.ylabel, x0 + 12, py + ph / 2, 12, 0.5, 0.0, false, true);
}

// The circles and lines, clipped to the plot area.
void DrawData(cairo_t* cr, const PlotPanel& p, const PanelFrame& f) {
  const double px = f.px, py = f.py, pw = f.pw, ph = f.ph;
  const Range &rx = f.rx, &ry = f.ry;
  const auto X = [&f](double v) { return f.X(v); };
  const auto Y = [&f](double v) { return f.Y(v); };
  const auto ty = [&f](double v) { return f.ty(v); };
  cairo_save(cr);
  cairo_rectangle(cr, px, py, pw, ph);
  cairo_clip(cr);
  const double dash[] = {5.0, 3.0};
  for (const auto& c : p.circles) {
    SetColor(cr, c.color);
    cairo_set_line_width(cr, c.width_px);
    cairo_set_dash(cr, dash, c.dashed ? 2 : 0, 0);
    cairo_save(cr);
    cairo_translate(cr, X(c.cx), Y(c.cy));
    cairo_scale(cr, c.radius * pw / (rx.hi - rx.lo), c.radius * ph / (ry.hi - ry.lo));
    cairo_arc(cr, 0, 0, 1, 0, 2 * M_PI);
    cairo_restore(cr);
    cairo_stroke(cr);
  }
  for (const auto& l : p.lines) {
    SetColor(cr, l.color, l.alpha);
    cairo_set_line_width(cr, l.width_px);
    cairo_set_dash(cr, dash, l.dashed ? 2 : 0, 0);
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    if (l.line) {
      bool pen = false;
      for (size_t i = 0; i < l.x.size(); ++i) {
        const double yy = ty(l.y[i]);
        if (!std::isfinite(l.x[i]) || !std::isfinite(yy)) {
          pen = false;
          continue;
        }
        if (pen)
          cairo_line_to(cr, X(l.x[i]), Y(yy));
        else
          cairo_move_to(cr, X(l.x[i]), Y(yy));
        pen = true;
      }
      cairo_stroke(cr);
    }
    if (l.markers)
      for (size_t i = 0; i < l.x.size(); ++i) {
        const double yy = ty(l.y[i]);
        if (!std::isfinite(l.x[i]) || !std::isfinite(yy)) continue;
        cairo_arc(cr, X(l.x[i]), Y(yy), std::max(1.5, l.width_px * 1.3), 0, 2 * M_PI);
        cairo_fill(cr);
      }
  }
  cairo_set_dash(cr, dash, 0, 0);
  cairo_restore(cr);
}

// The legend (top right) of the labelled lines and circles.
void DrawLegend(cairo_t* cr, const PlotPanel& p, const PanelFrame& f) {
  const double px = f.px, py = f.py, pw = f.pw;
  const double dash[] = {5.0, 3.0};
  std::vector<std::pair<std::string, Rgb>> entries;
  std::vector<bool> dashed;
  for (const auto& l : p.lines)
    if (!l.label.empty()) entries.push_back({l.label, l.color}), dashed.push_back(l.dashed);
  for (const auto& c : p.circles)
    if (!c.label.empty()) entries.push_back({c.label, c.color}), dashed.push_back(c.dashed);
  if (entries.empty()) return;
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 11);
  double tw = 0;
  for (const auto& e : entries) {
    cairo_text_extents_t ex;
    cairo_text_extents(cr, e.first.c_str(), &ex);
    tw = std::max(tw, ex.x_advance);
  }
  const double lh = 16, bw = tw + 40, bh = lh * entries.size() + 8;
  const double bx = px + pw - bw - 6, by = py + 6;
  cairo_set_source_rgba(cr, 1, 1, 1, 0.85);
  cairo_rectangle(cr, bx, by, bw, bh);
  cairo_fill_preserve(cr);
  cairo_set_source_rgb(cr, 0.7, 0.7, 0.7);
  cairo_set_line_width(cr, 0.8);
  cairo_stroke(cr);
  for (size_t i = 0; i < entries.size(); ++i) {
    const double yy = by + 4 + lh * (i + 0.5);
    SetColor(cr, entries[i].second);
    cairo_set_line_width(cr, 2.0);
    cairo_set_dash(cr, dash, dashed[i] ? 2 : 0, 0);
    cairo_move_to(cr, bx + 6, yy);
    cairo_line_to(cr, bx + 28, yy);
    cairo_stroke(cr);
    cairo_set_dash(cr, dash, 0, 0);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    Text(cr, entries[i].first, bx + 34, yy, 11, 0.0, 0.5);
  }
}

void DrawPanel(cairo_t* cr, const PlotPanel& p, double x0, double y0, double w, double h) {
  const PanelFrame f = FramePanel(p, x0, y0, w, h);
  DrawAxes(cr, p, f, x0, y0, h);
  DrawData(cr, p, f);
  if (p.legend) DrawLegend(cr, p, f);
}

}  // namespace

void WriteFigurePng(const fs::path& path, const std::vector<PlotPanel>& panels,
                    const FigureOptions& o) {
  CWP_THROW_IF(panels.empty(), "figure: no panels for ", path.string());
  CWP_THROW_IF(o.columns < 1 || o.panel_width_px < 100 || o.panel_height_px < 100,
               "figure: columns >= 1 and panels >= 100x100 px required");
  const int cols = std::min<int>(o.columns, static_cast<int>(panels.size()));
  const int rows = static_cast<int>((panels.size() + cols - 1) / cols);
  const int header = o.title.empty() ? 0 : 34;
  const int W = cols * o.panel_width_px, H = rows * o.panel_height_px + header;
  cairo_surface_t* surface = cairo_image_surface_create(CAIRO_FORMAT_RGB24, W, H);
  cairo_t* cr = cairo_create(surface);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  if (!o.title.empty()) {
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, o.title, W / 2.0, 9, 16, 0.5, 0.0, true);
  }
  try {
    for (size_t i = 0; i < panels.size(); ++i)
      DrawPanel(cr, panels[i], static_cast<double>((i % cols) * o.panel_width_px),
                header + static_cast<double>((i / cols) * o.panel_height_px), o.panel_width_px,
                o.panel_height_px);
  } catch (...) {
    cairo_destroy(cr);
    cairo_surface_destroy(surface);
    throw;
  }
  cairo_destroy(cr);
  try {
    WriteFileAtomicWith(path, [&](const fs::path& tmp) {
      const cairo_status_t st = cairo_surface_write_to_png(surface, tmp.c_str());
      CWP_THROW_IF(st != CAIRO_STATUS_SUCCESS, path.string(), ": cannot write PNG (",
                   cairo_status_to_string(st), ")");
    });
  } catch (...) {
    cairo_surface_destroy(surface);
    throw;
  }
  cairo_surface_destroy(surface);
}

}  // namespace cwp

#pragma once
// PNG figures (cairo): panels of lines, markers and circles with axes, ticks,
// labels and a legend; enough for the reports' time series, PCA projections and
// projected 3-D trajectories. ViSP- and torch-free.
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace cwp {

struct Rgb {
  double r = 0, g = 0, b = 0;  ///< in [0, 1]
};
/// A qualitative palette (Tableau 10), cycled.
Rgb PaletteColor(int index);

struct PlotLine {
  std::vector<double> x, y;  ///< same length; non-finite points break the line
  Rgb color;
  double width_px = 1.6;
  double alpha = 1.0;
  std::string label;  ///< empty: not in the legend
  bool dashed = false;
  bool markers = false;  ///< a dot at every point (and no line if line = false)
  bool line = true;
};

struct PlotCircle {
  double cx = 0, cy = 0, radius = 1;  ///< in data units (round only with equal_aspect)
  Rgb color;
  double width_px = 1.2;
  bool dashed = true;
  std::string label;
};

struct PlotPanel {
  std::string title, xlabel, ylabel;
  std::vector<PlotLine> lines;
  std::vector<PlotCircle> circles;
  bool equal_aspect = false;  ///< one data unit is as long on both axes
  bool log_y = false;         ///< logarithmic y axis (non-positive values dropped)
  bool legend = true;
  std::optional<std::pair<double, double>> xlim, ylim;  ///< default: data range + 5%
};

struct FigureOptions {
  std::string title;  ///< above all panels
  int columns = 1;
  int panel_width_px = 640;
  int panel_height_px = 440;
};

/// Draws the panels row by row and writes a PNG atomically. Throws cwp::Error
/// when there are no panels, a line's x and y differ in length, or the file
/// cannot be written.
void WriteFigurePng(const std::filesystem::path& path, const std::vector<PlotPanel>& panels,
                    const FigureOptions& options = {});

/// "Nice" tick positions covering [lo, hi] (about `target` of them, steps 1, 2, 5 x 10^k).
std::vector<double> NiceTicks(double lo, double hi, int target = 6);
/// Ticks of a logarithmic axis spanning 10^lo10 .. 10^hi10, as values (not
/// exponents): whole decades (every k-th when there are more than `target`);
/// 1, 2, 5 times a decade when fewer than two decades fall inside; 1..9 times a
/// decade when even those give fewer than two.
std::vector<double> LogTicks(double lo10, double hi10, int target = 6);

}  // namespace cwp

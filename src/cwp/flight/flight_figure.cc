#include "cwp/flight/flight_figure.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/plot/figure.h"

namespace cwp {
namespace {

PlotPanel Panel(std::string title, std::string xlabel, std::string ylabel) {
  PlotPanel p;
  p.title = std::move(title);
  p.xlabel = std::move(xlabel);
  p.ylabel = std::move(ylabel);
  return p;
}

PlotLine Line(std::vector<double> x, std::vector<double> y, Rgb color) {
  PlotLine l;
  l.x = std::move(x);
  l.y = std::move(y);
  l.color = color;
  return l;
}

}  // namespace

void WriteFlightFigure(const std::filesystem::path& png, const FlightDataset& data,
                       const std::string& title) {
  auto col = [&](const char* name) {
    const auto it = std::find(data.extra_columns.begin(), data.extra_columns.end(), name);
    CWP_THROW_IF(it == data.extra_columns.end(), "flight figure: the data has no column '", name,
                 "'");
    return static_cast<int>(it - data.extra_columns.begin());
  };
  const int c_time = col("flight_time_s"), c_action = col("safety_action"),
            c_metric = col("controller_metric"), c_battery = col("battery_pct"),
            c_vx = col("v_ctrl_x");
  PlotPanel pos = Panel("position (pose source)", "flight time [s]", "[m]");
  PlotPanel cmd =
      Panel("velocity sent (solid) and controller output (dotted)", "flight time [s]", "[m/s]");
  PlotPanel metric = Panel("controller's distance to the goal: |e| (fly), |p - goal| [m] (PBVS)",
                           "flight time [s]", "");
  metric.log_y = true;
  PlotPanel safety =
      Panel("safety: 0 fly, 1 hover, 2 land, 3 stop; battery / 100", "flight time [s]", "");
  const char* axis[3] = {"x", "y", "z"};
  for (size_t k = 0; k < data.trajectories.size(); ++k) {
    const FlightTrajectory& tr = data.trajectories[k];
    std::vector<double> t(tr.size());
    for (int i = 0; i < tr.size(); ++i) t[i] = tr.extra(i, c_time);
    for (int a = 0; a < 3; ++a) {
      PlotLine p = Line(t, {}, PaletteColor(a));
      PlotLine s = Line(t, {}, PaletteColor(a));
      PlotLine o = Line(t, {}, PaletteColor(a));
      o.dashed = true;
      o.width_px = 1.0;
      for (int i = 0; i < tr.size(); ++i) {
        p.y.push_back(tr.p_WB(i, a));
        s.y.push_back(tr.v_cmd(i, a));
        o.y.push_back(tr.extra(i, c_vx + a));
      }
      if (k == 0) p.label = s.label = axis[a];
      pos.lines.push_back(std::move(p));
      cmd.lines.push_back(std::move(s));
      cmd.lines.push_back(std::move(o));
    }
    if (data.r_star && k == 0)
      for (int a = 0; a < 3; ++a) {
        PlotLine r =
            Line({t.front(), t.back()}, {(*data.r_star)[a], (*data.r_star)[a]}, PaletteColor(a));
        r.dashed = true;
        r.width_px = 1.0;
        if (a == 0) r.label = "r*";
        pos.lines.push_back(std::move(r));
      }
    PlotLine m = Line(t, {}, PaletteColor(3));
    PlotLine act = Line(t, {}, PaletteColor(3));
    PlotLine bat = Line(t, {}, PaletteColor(4));
    for (int i = 0; i < tr.size(); ++i) {
      m.y.push_back(tr.extra(i, c_metric));
      act.y.push_back(tr.extra(i, c_action));
      bat.y.push_back(tr.extra(i, c_battery) / 100.0);
    }
    if (k == 0) act.label = "action", bat.label = "battery / 100";
    metric.lines.push_back(std::move(m));
    safety.lines.push_back(std::move(act));
    safety.lines.push_back(std::move(bat));
  }
  safety.ylim = std::make_pair(-0.2, 3.2);
  FigureOptions fo;
  fo.title = title;
  fo.columns = 2;
  fo.panel_width_px = 560;
  fo.panel_height_px = 340;
  WriteFigurePng(png, {pos, cmd, metric, safety}, fo);
}

}  // namespace cwp

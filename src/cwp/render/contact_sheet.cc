#include "cwp/render/contact_sheet.h"

#include <algorithm>

#include "cwp/core/error.h"
#include "cwp/render/image_io.h"

namespace cwp {

GrayImage MakeContactSheet(const std::vector<GrayImage>& frames, const ContactSheetOptions& o) {
  CWP_THROW_IF(frames.empty(), "contact sheet: no frames");
  CWP_THROW_IF(o.columns <= 0, "contact sheet: columns must be > 0, got ", o.columns);
  CWP_THROW_IF(o.border_px < 0, "contact sheet: border_px must be >= 0, got ", o.border_px);
  int cw = 0, ch = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    CWP_THROW_IF(frames[i].empty(), "contact sheet: frame ", i, " is empty");
    cw = std::max(cw, frames[i].width);
    ch = std::max(ch, frames[i].height);
  }
  const int n = static_cast<int>(frames.size());
  const int cols = std::min(o.columns, n), rows = (n + cols - 1) / cols, b = o.border_px;
  GrayImage sheet(cols * cw + (cols + 1) * b, rows * ch + (rows + 1) * b, o.border_gray);
  for (int i = 0; i < n; ++i) {
    const int u0 = b + (i % cols) * (cw + b), v0 = b + (i / cols) * (ch + b);
    for (int v = 0; v < ch; ++v)
      for (int u = 0; u < cw; ++u) sheet.at(u0 + u, v0 + v) = 0;
    const GrayImage& f = frames[i];
    for (int v = 0; v < f.height; ++v)
      for (int u = 0; u < f.width; ++u) sheet.at(u0 + u, v0 + v) = f.at(u, v);
  }
  return sheet;
}

void WriteContactSheet(const std::filesystem::path& path, const std::vector<GrayImage>& frames,
                       const ContactSheetOptions& o) {
  WritePngAtomic(path, MakeContactSheet(frames, o));
}

}  // namespace cwp

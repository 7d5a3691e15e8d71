#include "cwp/render/contact_sheet.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "cwp/core/error.h"
#include "cwp/core/test_paths.h"
#include "cwp/render/image_io.h"

namespace cwp {
namespace {

TEST(ContactSheetTest, WrittenAndReReadable) {
  std::vector<GrayImage> frames;
  for (int i = 0; i < 10; ++i) {
    GrayImage g(64, 48);
    for (int v = 0; v < 48; ++v)
      for (int u = 0; u < 64; ++u)
        g.at(u, v) = static_cast<std::uint8_t>((u * 4 + v + 20 * i) % 200);
    frames.push_back(g);
  }
  const std::filesystem::path dir =
      std::filesystem::path(cwp::testing_util::BinaryDir()) / "contact_sheet_test";
  std::filesystem::remove_all(dir);
  const std::filesystem::path path = dir / "sub" / "sheet.png";
  ContactSheetOptions o;
  o.columns = 4;
  o.border_px = 2;
  WriteContactSheet(path, frames, o);
  ASSERT_TRUE(std::filesystem::exists(path));
  // Only the sheet, no temporary left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(path.parent_path()))
    files += e.is_regular_file();
  EXPECT_EQ(files, 1);
  const GrayImage back = ReadGrayImage(path);
  EXPECT_EQ(back.width, 4 * 64 + 5 * 2);
  EXPECT_EQ(back.height, 3 * 48 + 4 * 2);
  EXPECT_EQ(back.pixels, MakeContactSheet(frames, o).pixels);  // lossless
  EXPECT_EQ(back.at(0, 0), 255);                               // border
  EXPECT_EQ(back.at(2 + 64 + 2 + 5, 2 + 7), frames[1].at(5, 7));
  EXPECT_THROW(MakeContactSheet({}), Error);
  EXPECT_THROW(WritePngAtomic(dir / "empty.png", GrayImage()), Error);
}

}  // namespace
}  // namespace cwp

#include "cwp/render/image_io.h"

#include <png.h>
#include <visp3/core/vpException.h>
#include <visp3/core/vpImage.h>
#include <visp3/io/vpImageIo.h>

#include <cstring>
#include <string>
#include <system_error>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"

namespace cwp {

GrayImage ReadGrayImage(const std::filesystem::path& path) {
  std::error_code ec;
  CWP_THROW_IF(!std::filesystem::is_regular_file(path, ec), "image: no such file '", path.string(),
               "'");
  vpImage<unsigned char> I;
  try {
    vpImageIo::read(I, path.string());
  } catch (const std::exception& e) {
    throw Error("image: cannot read '" + path.string() + "' as an image: " + e.what());
  }
  CWP_THROW_IF(I.getWidth() == 0 || I.getHeight() == 0, "image: cannot read '", path.string(),
               "' as an image (empty result)");
  GrayImage out(static_cast<int>(I.getWidth()), static_cast<int>(I.getHeight()));
  std::memcpy(out.pixels.data(), I.bitmap, out.pixels.size());
  return out;
}

namespace {
void AppendToString(png_structp png, png_bytep data, png_size_t length) {
  auto* out = static_cast<std::string*>(png_get_io_ptr(png));
  out->append(reinterpret_cast<const char*>(data), length);
}
void PngError(png_structp png, png_const_charp msg) {
  auto* err = static_cast<std::string*>(png_get_error_ptr(png));
  *err = msg;
  png_longjmp(png, 1);
}
void PngWarning(png_structp, png_const_charp) {}

// Kept free of C++ objects with destructors between setjmp and longjmp.
bool EncodePng(const GrayImage& image, std::string* out, std::string* err) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, err, PngError, PngWarning);
  if (png == nullptr) {
    *err = "png_create_write_struct failed";
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    *err = "png_create_info_struct failed";
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, out, AppendToString, nullptr);
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.width),
               static_cast<png_uint_32>(image.height), 8, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int v = 0; v < image.height; ++v) {
    png_write_row(
        png, const_cast<png_bytep>(image.pixels.data() + static_cast<size_t>(v) * image.width));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}
}  // namespace

void WritePngAtomic(const std::filesystem::path& path, const GrayImage& image) {
  CWP_THROW_IF(image.empty() || image.width <= 0 || image.height <= 0 ||
                   image.pixels.size() != static_cast<size_t>(image.width) * image.height,
               "png: refusing to write an empty or inconsistent image to '", path.string(), "'");
  std::string bytes, err;
  CWP_THROW_IF(!EncodePng(image, &bytes, &err), "png: cannot encode '", path.string(), "': ", err);
  WriteFileAtomic(path, bytes);
}

}  // namespace cwp

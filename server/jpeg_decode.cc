#include "server/jpeg_decode.h"

#include <jpeglib.h>

#include <csetjmp>
#include <cstdint>
#include <cstdio>

#include "absl/strings/str_cat.h"

namespace vton::server {
namespace {

// Rows and columns decoded beyond a region's edges, so that the region's own pixels are
// those of a whole decode: chroma upsampling (4:2:0) reads the neighbouring chroma rows and
// columns. 16 is one iMCU of 4:2:0; tests/server check the pixels against a whole decode.
constexpr int kRegionMargin = 16;

// libjpeg reports a fatal error through error_exit, which must not return: it jumps back
// to the setjmp of Decode (or Finish) with the message kept.
struct ErrorManager {
  jpeg_error_mgr mgr;
  jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void OnError(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<ErrorManager*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  longjmp(e->jump, 1);
}

void OnMessage(j_common_ptr, int) {}  // warnings (corrupt data) and traces: not printed

// Everything the decoding changes lives in the caller's frame, not in the frame that
// calls setjmp: after a longjmp, locals of that frame changed since the setjmp would be
// indeterminate (C11 7.13.2.1), and these are read (the decoder is destroyed, the message
// reported).
struct Decoder {
  jpeg_decompress_struct cinfo{};
  ErrorManager err{};
  bool created = false;
  ~Decoder() {
    if (created) jpeg_destroy_decompress(&cinfo);
  }
};

// The markers up to the first scan (jpeg_read_header), no pixel.
bool ReadHeader(const std::string& bytes, Decoder* d) {
  d->cinfo.err = jpeg_std_error(&d->err.mgr);
  d->err.mgr.error_exit = OnError;
  d->err.mgr.emit_message = OnMessage;
  if (setjmp(d->err.jump)) return false;
  jpeg_create_decompress(&d->cinfo);
  d->created = true;
  jpeg_mem_src(&d->cinfo, reinterpret_cast<const unsigned char*>(bytes.data()), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&d->cinfo, TRUE);
  return true;
}

// The whole image (region null: *image is made at the JPEG's size), or the rows and
// columns of *region (plus kRegionMargin, clipped) into *image, which the caller made at the
// JPEG's size; *region becomes what was decoded (libjpeg-turbo widens the columns to
// whole iMCUs).
bool Decode(const std::string& bytes, Decoder* d, cv::Mat* image, cv::Rect* region) {
  if (!ReadHeader(bytes, d)) return false;
  if (setjmp(d->err.jump)) return false;  // ReadHeader's jump point is gone with its frame
  d->cinfo.out_color_space = JCS_EXT_BGR;  // grey sources too (a CMYK one is refused)
  jpeg_start_decompress(&d->cinfo);
  const int width = static_cast<int>(d->cinfo.output_width), height = static_cast<int>(d->cinfo.output_height);
  if (region == nullptr) {
    image->create(height, width, CV_8UC3);
    while (d->cinfo.output_scanline < d->cinfo.output_height) {
      JSAMPROW row = image->ptr(static_cast<int>(d->cinfo.output_scanline));
      jpeg_read_scanlines(&d->cinfo, &row, 1);
    }
    return true;
  }
  if (image->cols != width || image->rows != height) {
    std::snprintf(d->err.message, sizeof(d->err.message), "it is %dx%d, the image to fill is %dx%d", width, height,
                  image->cols, image->rows);
    return false;
  }
  const int m = kRegionMargin;
  const cv::Rect want = cv::Rect(region->x - m, region->y - m, region->width + 2 * m, region->height + 2 * m) &
                        cv::Rect(0, 0, width, height);
  if (want.empty()) {
    *region = {};
    return true;
  }
  JDIMENSION x0 = static_cast<JDIMENSION>(want.x), w = static_cast<JDIMENSION>(want.width);
  if (want.width < width) jpeg_crop_scanline(&d->cinfo, &x0, &w);  // x0 down, w up, to iMCU edges
  if (want.y > 0) jpeg_skip_scanlines(&d->cinfo, static_cast<JDIMENSION>(want.y));  // entropy-decoded only
  const JDIMENSION y1 = static_cast<JDIMENSION>(want.y + want.height);
  while (d->cinfo.output_scanline < y1) {
    JSAMPROW row = image->ptr(static_cast<int>(d->cinfo.output_scanline)) + 3 * x0;
    jpeg_read_scanlines(&d->cinfo, &row, 1);
  }
  *region = cv::Rect(static_cast<int>(x0), want.y, static_cast<int>(w), want.height);
  return true;
}

// Every row is in: what follows the scan (markers of corrupt data, garbage after it) no
// longer matters, as for cv::imdecode.
void Finish(Decoder* d) {
  if (setjmp(d->err.jump) == 0) jpeg_finish_decompress(&d->cinfo);
}

}  // namespace

absl::StatusOr<JpegInfo> ReadJpegHeader(const std::string& bytes) {
  const size_t n = bytes.size();
  if (n == 0) return absl::InvalidArgumentError("frame.jpeg is empty");
  Decoder decoder;  // in this frame, not ReadHeader's (the one that calls setjmp)
  if (!ReadHeader(bytes, &decoder)) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame.jpeg (", n, " bytes) is not a JPEG that can be read: ", decoder.err.message));
  }
  JpegInfo info;
  info.width = static_cast<int>(decoder.cinfo.image_width);
  info.height = static_cast<int>(decoder.cinfo.image_height);
  info.complete = n >= 2 && static_cast<uint8_t>(bytes[n - 2]) == 0xFF && static_cast<uint8_t>(bytes[n - 1]) == 0xD9;
  return info;
}

absl::StatusOr<cv::Mat> DecodeJpegBgr(const std::string& bytes) {
  if (bytes.empty()) return absl::InvalidArgumentError("frame.jpeg is empty");
  Decoder decoder;  // destroys libjpeg's state on every path, an exception's too
  cv::Mat image;
  if (!Decode(bytes, &decoder, &image, nullptr)) {
    return absl::InvalidArgumentError(absl::StrCat("frame.jpeg could not be decoded: ", decoder.err.message));
  }
  Finish(&decoder);
  return image;
}

absl::StatusOr<cv::Rect> DecodeJpegBgrRegion(const std::string& bytes, const cv::Rect& region, cv::Mat* image) {
  if (bytes.empty()) return absl::InvalidArgumentError("frame.jpeg is empty");
  if (image == nullptr || image->type() != CV_8UC3) {
    return absl::InvalidArgumentError("DecodeJpegBgrRegion: image must be a CV_8UC3 of the JPEG's size");
  }
  Decoder decoder;
  cv::Rect decoded = region;
  if (!Decode(bytes, &decoder, image, &decoded)) {
    return absl::InvalidArgumentError(absl::StrCat("frame.jpeg could not be decoded: ", decoder.err.message));
  }
  // Down to the last row: read on to the end, as DecodeJpegBgr. Else the decoder is
  // destroyed mid-image (jpeg_destroy aborts it).
  if (decoded.y + decoded.height == image->rows) Finish(&decoder);
  return decoded;
}

}  // namespace vton::server

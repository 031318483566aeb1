#include "server/jpeg_decode.h"

#include <jpeglib.h>

#include <csetjmp>
#include <cstdio>

#include "absl/strings/str_cat.h"

namespace vton::server {
namespace {

// libjpeg reports a fatal error through error_exit, which must not return: it jumps back
// to DecodeJpegBgr with the message kept.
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

}  // namespace

absl::StatusOr<cv::Mat> DecodeJpegBgr(const std::string& bytes) {
  if (bytes.empty()) return absl::InvalidArgumentError("frame.jpeg is empty");
  jpeg_decompress_struct cinfo{};
  ErrorManager err{};
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = OnError;
  err.mgr.emit_message = OnMessage;
  // Declared before setjmp and not read after a jump (only destroyed): its buffer, if
  // any, is released on the error path too.
  cv::Mat image;
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&cinfo);
    return absl::InvalidArgumentError(absl::StrCat("frame.jpeg could not be decoded: ", err.message));
  }
  jpeg_create_decompress(&cinfo);
  jpeg_mem_src(&cinfo, reinterpret_cast<const unsigned char*>(bytes.data()), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&cinfo, TRUE);
  cinfo.out_color_space = JCS_EXT_BGR;  // grey sources too (a CMYK one is refused)
  jpeg_start_decompress(&cinfo);
  image.create(static_cast<int>(cinfo.output_height), static_cast<int>(cinfo.output_width), CV_8UC3);
  while (cinfo.output_scanline < cinfo.output_height) {
    JSAMPROW row = image.ptr(static_cast<int>(cinfo.output_scanline));
    jpeg_read_scanlines(&cinfo, &row, 1);
  }
  // Every row is in: what follows the scan (markers of corrupt data, garbage after it)
  // no longer matters, as for cv::imdecode.
  if (setjmp(err.jump) == 0) jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  return image;
}

}  // namespace vton::server

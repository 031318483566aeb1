#include "server/jpeg_decode.h"

#include <jpeglib.h>

#include <csetjmp>
#include <cstdio>

#include "absl/strings/str_cat.h"

namespace vton::server {
namespace {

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

bool Decode(const std::string& bytes, Decoder* d, cv::Mat* image) {
  d->cinfo.err = jpeg_std_error(&d->err.mgr);
  d->err.mgr.error_exit = OnError;
  d->err.mgr.emit_message = OnMessage;
  if (setjmp(d->err.jump)) return false;
  jpeg_create_decompress(&d->cinfo);
  d->created = true;
  jpeg_mem_src(&d->cinfo, reinterpret_cast<const unsigned char*>(bytes.data()), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&d->cinfo, TRUE);
  d->cinfo.out_color_space = JCS_EXT_BGR;  // grey sources too (a CMYK one is refused)
  jpeg_start_decompress(&d->cinfo);
  image->create(static_cast<int>(d->cinfo.output_height), static_cast<int>(d->cinfo.output_width), CV_8UC3);
  while (d->cinfo.output_scanline < d->cinfo.output_height) {
    JSAMPROW row = image->ptr(static_cast<int>(d->cinfo.output_scanline));
    jpeg_read_scanlines(&d->cinfo, &row, 1);
  }
  return true;
}

// Every row is in: what follows the scan (markers of corrupt data, garbage after it) no
// longer matters, as for cv::imdecode.
void Finish(Decoder* d) {
  if (setjmp(d->err.jump) == 0) jpeg_finish_decompress(&d->cinfo);
}

}  // namespace

absl::StatusOr<cv::Mat> DecodeJpegBgr(const std::string& bytes) {
  if (bytes.empty()) return absl::InvalidArgumentError("frame.jpeg is empty");
  Decoder decoder;  // destroys libjpeg's state on every path, an exception's too
  cv::Mat image;
  if (!Decode(bytes, &decoder, &image)) {
    return absl::InvalidArgumentError(absl::StrCat("frame.jpeg could not be decoded: ", decoder.err.message));
  }
  Finish(&decoder);
  return image;
}

}  // namespace vton::server

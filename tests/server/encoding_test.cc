// The server's frame codecs on their own: JPEG frames decoded by libjpeg-turbo straight
// to BGR (jpeg_decode.h) and leg masks run-length encoded over their footprint only
// (result_encoder.h).
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "server/jpeg_decode.h"
#include "server/result_encoder.h"

namespace vton::server {
namespace {

std::string Jpeg(const cv::Mat& image, int quality = 90) {
  std::vector<uchar> bytes;
  cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, quality});
  return std::string(bytes.begin(), bytes.end());
}

cv::Mat Scene() {
  cv::Mat m(480, 640, CV_8UC3);
  cv::randu(m, 0, 255);
  cv::GaussianBlur(m, m, cv::Size(9, 9), 3);
  cv::rectangle(m, cv::Rect(100, 200, 180, 90), cv::Scalar(20, 40, 230), cv::FILLED);  // red in BGR
  return m;
}

TEST(JpegDecode, SamePixelsAsOpenCv) {
  const std::string bytes = Jpeg(Scene());
  auto ours = DecodeJpegBgr(bytes);
  ASSERT_TRUE(ours.ok()) << ours.status();
  const cv::Mat theirs = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, (void*)bytes.data()),
                                      cv::IMREAD_COLOR);
  ASSERT_EQ(ours->size(), theirs.size());
  ASSERT_EQ(ours->type(), CV_8UC3);
  EXPECT_EQ(cv::norm(*ours, theirs, cv::NORM_INF), 0);
  // BGR, not RGB: the red box is red.
  const cv::Vec3b px = ours->at<cv::Vec3b>(245, 190);
  EXPECT_GT(px[2], 180);
  EXPECT_LT(px[0], 70);
}

TEST(JpegDecode, GreyJpegBecomesBgr) {
  cv::Mat grey;
  cv::cvtColor(Scene(), grey, cv::COLOR_BGR2GRAY);
  auto ours = DecodeJpegBgr(Jpeg(grey));
  ASSERT_TRUE(ours.ok()) << ours.status();
  EXPECT_EQ(ours->type(), CV_8UC3);
  EXPECT_EQ(ours->size(), grey.size());
}

TEST(JpegDecode, ErrorsNameTheFieldAndLibjpegsReason) {
  auto empty = DecodeJpegBgr("");
  EXPECT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("frame.jpeg is empty"), std::string::npos);
  auto text = DecodeJpegBgr("this is not a JPEG at all");
  ASSERT_FALSE(text.ok());
  EXPECT_NE(text.status().message().find("frame.jpeg could not be decoded: "), std::string::npos) << text.status();
  // A header and nothing else: libjpeg's fatal error, not a crash.
  const std::string bytes = Jpeg(Scene());
  auto cut = DecodeJpegBgr(bytes.substr(0, 200));
  EXPECT_FALSE(cut.ok());
}

TEST(JpegDecode, CorruptDataDecodesLikeOpenCv) {
  std::string bytes = Jpeg(Scene());
  for (size_t i = 700; i + 2 < bytes.size(); i += 11) bytes[i] = static_cast<char>(i * 31);
  auto ours = DecodeJpegBgr(bytes);
  const cv::Mat theirs = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, bytes.data()),
                                      cv::IMREAD_COLOR);
  ASSERT_TRUE(ours.ok()) << ours.status() << "; OpenCV: " << (theirs.empty() ? "fails too" : "decodes");
  EXPECT_EQ(ours->size(), cv::Size(640, 480));
  if (!theirs.empty()) {
    EXPECT_EQ(cv::norm(*ours, theirs, cv::NORM_INF), 0);  // the same noise
  }
}

std::vector<uint32_t> Rle(const cv::Mat& m) { return EncodeRle(m); }

TEST(EncodeRle, FootprintOnlyEqualsTheWholeScan) {
  cv::RNG rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    cv::Mat mask = cv::Mat::zeros(48, 64, CV_8U);
    const cv::Rect content(rng.uniform(0, 40), rng.uniform(0, 30), rng.uniform(0, 25), rng.uniform(0, 19));
    cv::Mat noise(content.size(), CV_8U);
    if (content.area() > 0) {
      rng.fill(noise, cv::RNG::UNIFORM, 0, 2);
      noise.copyTo(mask(content));
    }
    const auto full = Rle(mask);
    EXPECT_EQ(EncodeRle(mask, content), full) << "trial " << trial;
    uint64_t sum = 0;
    for (uint32_t r : full) sum += r;
    EXPECT_EQ(sum, 48u * 64u);
  }
  // Edge cases: the content at the frame's border, the whole frame, nothing.
  cv::Mat mask = cv::Mat::zeros(4, 5, CV_8U);
  mask.row(3).setTo(1);
  mask.col(4).setTo(1);
  EXPECT_EQ(EncodeRle(mask, cv::Rect(0, 0, 5, 4)), Rle(mask));
  EXPECT_EQ(EncodeRle(mask, cv::Rect(-3, -3, 100, 100)), Rle(mask));
  EXPECT_EQ(EncodeRle(cv::Mat::zeros(4, 5, CV_8U), cv::Rect()), (std::vector<uint32_t>{20}));
  EXPECT_EQ(Rle(cv::Mat::ones(2, 2, CV_8U)), (std::vector<uint32_t>{0, 4}));
}

}  // namespace
}  // namespace vton::server

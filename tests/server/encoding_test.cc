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

// A tracked frame is decoded only where its crops read: inside the region the pixels are
// a whole decode's, at any place (the frame's edges, odd offsets), for colour (OpenCV's
// 4:2:0, whose chroma upsampling reads neighbouring rows and columns) and grey.
TEST(JpegDecode, RegionHasTheWholeDecodesPixels) {
  cv::Mat grey;
  cv::cvtColor(Scene(), grey, cv::COLOR_BGR2GRAY);
  for (const bool subsampled : {true, false}) {
    const std::string bytes = Jpeg(subsampled ? Scene() : grey);
    auto whole = DecodeJpegBgr(bytes);
    ASSERT_TRUE(whole.ok()) << whole.status();
    for (const cv::Rect want : {cv::Rect(100, 200, 180, 90), cv::Rect(0, 0, 37, 41), cv::Rect(603, 439, 37, 41),
                                cv::Rect(321, 3, 5, 477), cv::Rect(-20, 300, 700, 30), cv::Rect(0, 0, 640, 480)}) {
      cv::Mat part(480, 640, CV_8UC3, cv::Scalar(1, 2, 3));
      auto decoded = DecodeJpegBgrRegion(bytes, want, &part);
      ASSERT_TRUE(decoded.ok()) << decoded.status();
      const cv::Rect in = want & cv::Rect(0, 0, 640, 480);
      EXPECT_EQ(*decoded & in, in) << "the decoded rectangle holds the region";
      EXPECT_EQ(cv::norm(part(in), (*whole)(in), cv::NORM_INF), 0)
          << "region " << want << (subsampled ? " colour" : " grey");
      if (in.area() < 640 * 480 / 4) {  // and the rest was left alone: not a whole decode
        EXPECT_LT(decoded->area(), 640 * 480 / 2) << want;
        EXPECT_EQ(part.at<cv::Vec3b>(in.y < 240 ? 479 : 0, in.x < 320 ? 639 : 0), cv::Vec3b(1, 2, 3)) << want;
      }
    }
  }
}

TEST(JpegDecode, RegionOutsideTheFrameOrOfTheWrongImage) {
  const std::string bytes = Jpeg(Scene());
  cv::Mat part(480, 640, CV_8UC3, cv::Scalar(1, 2, 3));
  auto none = DecodeJpegBgrRegion(bytes, cv::Rect(700, 10, 20, 20), &part);
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_TRUE(none->empty());
  EXPECT_EQ(cv::countNonZero(part.reshape(1) != cv::Mat(part.reshape(1).size(), CV_8U, cv::Scalar(0))),
            640 * 480 * 3);  // untouched (1, 2, 3) everywhere
  cv::Mat small(240, 320, CV_8UC3);
  auto wrong = DecodeJpegBgrRegion(bytes, cv::Rect(0, 0, 10, 10), &small);
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("640x480"), std::string::npos) << wrong.status();
  EXPECT_NE(wrong.status().message().find("320x240"), std::string::npos) << wrong.status();
  auto cut = DecodeJpegBgrRegion(bytes.substr(0, 200), cv::Rect(0, 0, 10, 10), &part);
  EXPECT_FALSE(cut.ok());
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

TEST(EncodeRle, APartPlacedInTheFrameEqualsTheFrameItMakes) {
  cv::RNG rng(11);
  const cv::Size frame(64, 48);
  for (int trial = 0; trial < 50; ++trial) {
    // Some parts hang over the frame's edges: what falls outside is not encoded.
    const cv::Point at(rng.uniform(-10, 60), rng.uniform(-10, 45));
    cv::Mat part(rng.uniform(1, 30), rng.uniform(1, 30), CV_8U);
    rng.fill(part, cv::RNG::UNIFORM, 0, 2);
    cv::Mat whole = cv::Mat::zeros(frame, CV_8U);
    const cv::Rect inside = cv::Rect(at, part.size()) & cv::Rect(cv::Point(), frame);
    if (inside.area() > 0) part(inside - at).copyTo(whole(inside));
    EXPECT_EQ(EncodeRle(frame, part, at), Rle(whole)) << "trial " << trial;
  }
}

}  // namespace
}  // namespace vton::server

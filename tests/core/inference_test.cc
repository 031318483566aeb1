// The three networks in C++ over OpenCV DNN, with models the project's own training made
// (the training.smoke test exports them) on images vton-synth made.
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/side_classifier.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <opencv2/imgproc.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/dataset/dataset.h"
#include "core/inference/onnx_model.h"
#include "core/inference/preprocess.h"

namespace vton::core::inference {
namespace {

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

TEST(DecodeHeatmaps, RecoversSubPixelPeaks) {
  const int shape[] = {2, 40, 40};
  cv::Mat hm(3, shape, CV_32F);
  const Eigen::Vector2d truth[] = {{12.3, 20.7}, {30.6, 5.2}};
  for (int k = 0; k < 2; ++k) {
    for (int y = 0; y < 40; ++y) {
      for (int x = 0; x < 40; ++x) {
        hm.at<float>(k, y, x) = static_cast<float>(
            0.9 * std::exp(-((x - truth[k].x()) * (x - truth[k].x()) + (y - truth[k].y()) * (y - truth[k].y())) / 4.5));
      }
    }
  }
  const std::vector<geometry::Keypoint2d> found = DecodeHeatmaps(hm);
  ASSERT_EQ(found.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_LT((found[k].px - truth[k]).norm(), 0.15) << k;  // quadratic refinement of a Gaussian
    EXPECT_GT(found[k].confidence, 0.8);
    EXPECT_LE(found[k].confidence, 1.0);
  }
}

TEST(CropFromFrame, MatchesTheTrainingCrop) {
  // dataset.py: side = 1.35 * max(w, h), centred on the box, scaled to 160.
  const cv::Matx23d m = CropFromFrame({100, 50, 80, 40}, 160, 1.35);
  const double s = 160 / (1.35 * 80);
  EXPECT_NEAR(m(0, 0), s, 1e-12);
  EXPECT_NEAR(m(0, 0) * 140 + m(0, 2), 80.0, 1e-9);  // box centre -> crop centre
  EXPECT_NEAR(m(1, 1) * 70 + m(1, 2), 80.0, 1e-9);
  // Mirrored (a left shoe): crop x -> 159 - x, as crop_transform(flip=True).
  const cv::Matx23d f = CropFromFrame({100, 50, 80, 40}, 160, 1.35, /*mirror=*/true);
  for (double x : {100.0, 140.0, 171.5}) {
    EXPECT_NEAR(f(0, 0) * x + f(0, 2), 159.0 - (m(0, 0) * x + m(0, 2)), 1e-9);
  }
  EXPECT_NEAR(f(1, 1) * 70 + f(1, 2), 80.0, 1e-9);
}

// WarpToBlob's one pass (a table of the normalized levels) writes the floats that
// convertTo and split wrote before it: bit for bit, in every plane, for several crops.
TEST(WarpToBlob, SameFloatsAsConvertToAndSplit) {
  cv::Mat frame(480, 640, CV_8UC3);
  cv::randu(frame, 0, 256);
  const std::vector<cv::Matx23d> ts = {CropFromFrame({300, 200, 60, 40}, 128, 1.35),
                                       CropFromFrame({10, 400, 90, 70}, 128, 1.35, /*mirror=*/true),
                                       CropFromFrame({-20, -10, 200, 150}, 128, 1.35)};
  const cv::Mat blob = WarpToBlob(frame, ts, 128, cv::INTER_LINEAR);
  ASSERT_EQ(blob.size[0], 3);
  for (int i = 0; i < 3; ++i) {
    cv::Mat crop, f;
    cv::warpAffine(frame, crop, cv::Mat(ts[i]), {128, 128}, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                   cv::Scalar(114, 114, 114));
    crop.convertTo(f, CV_32F, 1.0 / (255.0 * 0.25), -0.5 / 0.25);
    std::vector<cv::Mat> planes;
    cv::split(f, planes);
    for (int c = 0; c < 3; ++c) {
      const cv::Mat got(128, 128, CV_32F, const_cast<float*>(blob.ptr<float>(i, c)));
      EXPECT_EQ(std::memcmp(got.data, planes[c].data, 128 * 128 * sizeof(float)), 0) << "crop " << i << " plane " << c;
    }
  }
  // The normalization itself, (x / 255 - 0.5) / 0.25 per plane in B, G, R order.
  const cv::Mat flat(480, 640, CV_8UC3, cv::Scalar(10, 128, 250));
  const cv::Mat one = WarpToBlob(flat, {ts[0]}, 128, cv::INTER_LINEAR);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(one.ptr<float>(0, c)[64 * 128 + 64], ((c == 0 ? 10 : c == 1 ? 128 : 250) / 255.0 - 0.5) / 0.25, 1e-5);
  }
}

// A server decodes a tracked frame only inside CropSourceRect: a crop warped from a frame
// that holds nothing else (noise everywhere outside the rectangle) is the same crop, for
// boxes inside the frame, on its edges, mirrored, small (upsampled) and large.
TEST(CropSourceRect, HoldsEveryPixelTheCropReads) {
  cv::Mat frame(480, 640, CV_8UC3);
  cv::randu(frame, 0, 255);
  cv::GaussianBlur(frame, frame, cv::Size(7, 7), 2);
  const geometry::Box2f boxes[] = {{300, 200, 60, 40}, {0, 0, 50, 90}, {600, 440, 80, 60},
                                   {250.3f, 101.7f, 11.2f, 7.9f}, {-30, 200, 500, 300}};
  for (const auto& b : boxes) {
    for (bool mirror : {false, true}) {
      for (int size : {96, 128}) {
        const cv::Matx23d m = CropFromFrame(b, size, 1.35, mirror);
        const cv::Rect r = CropSourceRect(m, size, frame.size());
        ASSERT_FALSE(r.empty());
        EXPECT_EQ(r & cv::Rect(0, 0, 640, 480), r);
        cv::Mat only(frame.size(), CV_8UC3);
        cv::randu(only, 0, 255);
        frame(r).copyTo(only(r));
        const cv::Mat a = WarpToBlob(frame, {m}, size, cv::INTER_LINEAR), c = WarpToBlob(only, {m}, size, cv::INTER_LINEAR);
        EXPECT_EQ(cv::norm(a.reshape(1, 1), c.reshape(1, 1), cv::NORM_INF), 0)
            << "box (" << b.x << ", " << b.y << ", " << b.width << ", " << b.height << ") size " << size
            << (mirror ? " mirrored" : "") << ", source " << r;
        // Not the whole frame for a box well inside it.
        if (b.width < 100) {
          EXPECT_LT(r.area(), 640 * 480 / 4);
        }
      }
    }
  }
  // A crop wholly outside the frame reads nothing.
  EXPECT_TRUE(CropSourceRect(CropFromFrame({900, 900, 20, 20}, 96, 1.35), 96, frame.size()).empty());
}

// The separable fast path gives OpenCV's warpAffine mask but for pixels on the outline,
// where the two round the sampling position differently (OpenCV to 1/32 pixel).
TEST(LegMaskCrop, InFootprintIsTheWarpedMaskOfItsLogits) {
  cv::RNG rng(5);
  const geometry::Box2f boxes[] = {{300, 200, 60, 40}, {0, 0, 50, 90}, {600, 440, 80, 60}, {-30, 200, 500, 300}};
  for (const auto& b : boxes) {
    for (bool mirror : {false, true}) {
      LegMaskCrop leg;
      leg.logits.create(32, 32, CV_32F);
      rng.fill(leg.logits, cv::RNG::UNIFORM, -4, 4);
      cv::GaussianBlur(leg.logits, leg.logits, cv::Size(5, 5), 1.5);
      leg.heatmap_from_frame = CropFromFrame(b, 128, 1.35, mirror) * 0.25;
      leg.heatmap_from_frame(0, 2) += 0.125 - 0.5;
      leg.heatmap_from_frame(1, 2) += 0.125 - 0.5;
      leg.footprint_px = CropSourceRect(CropFromFrame(b, 128, 1.35, mirror), 128, cv::Size(640, 480));
      ASSERT_GT(leg.footprint_px.area(), 0);
      const cv::Mat got = leg.InFootprint();
      ASSERT_EQ(got.size(), leg.footprint_px.size());
      cv::Matx23d m = leg.heatmap_from_frame;
      m(0, 2) += m(0, 0) * leg.footprint_px.x;
      m(1, 2) += m(1, 1) * leg.footprint_px.y;
      cv::Mat prob;
      cv::warpAffine(leg.logits, prob, cv::Mat(m), leg.footprint_px.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                     cv::BORDER_CONSTANT, cv::Scalar(-LegMaskCrop::kOutsideLogit));
      const cv::Mat want = prob > 0;
      const cv::Mat differ = got != want;
      EXPECT_GT(cv::countNonZero(want), 0);
      EXPECT_LE(cv::countNonZero(differ), 0.01 * got.total()) << "box x " << b.x << (mirror ? " mirrored" : "");
      // Where they differ, the logit is within rounding of the threshold.
      for (int y = 0; y < got.rows; ++y) {
        for (int x = 0; x < got.cols; ++x) {
          if (differ.at<uchar>(y, x)) {
            EXPECT_LT(std::abs(prob.at<float>(y, x)), 0.2f) << x << ", " << y;
          }
        }
      }
      // And the frame-sized mask is the footprint's, pasted.
      const cv::Mat frame = leg.InFrame(cv::Size(640, 480));
      EXPECT_EQ(cv::countNonZero(frame), cv::countNonZero(got));
      EXPECT_EQ(cv::countNonZero(frame(leg.footprint_px) != got), 0);
    }
  }
}

// The smoke-trained KeyPointLoc and the small synthetic set (ctest sets both paths).
class TrainedKeyPointLoc : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string model = Env("VTON_TEST_KEYPOINTLOC_ONNX"), index = Env("VTON_TEST_DATASET");
    if (model.empty() || index.empty()) GTEST_SKIP() << "run through ctest (needs the smoke-trained model)";
    auto k = KeyPointLoc::Create({model});
    ASSERT_TRUE(k.ok()) << k.status();
    kpl = std::move(*k);
    auto d = dataset::LoadDataset(index);
    ASSERT_TRUE(d.ok()) << d.status();
    ds = std::move(*d);
  }
  std::unique_ptr<KeyPointLoc> kpl;
  dataset::Dataset ds;
};

TEST_F(TrainedKeyPointLoc, RunsBatched) {
  int checked = 0;
  for (const auto& im : ds.images) {
    if (im.shoes.empty()) continue;
    const cv::Mat frame = cv::imread(ds.root + "/" + im.file, cv::IMREAD_COLOR);
    ASSERT_FALSE(frame.empty());
    std::vector<geometry::Box2f> boxes;
    std::vector<shoe::Side> sides;
    for (const auto& s : im.shoes) {
      boxes.push_back(s.box_px);
      sides.push_back(s.side);
    }
    auto batched = kpl->Run(frame, boxes, sides);
    ASSERT_TRUE(batched.ok()) << batched.status();
    ASSERT_EQ(batched->size(), boxes.size());
    for (size_t b = 0; b < boxes.size(); ++b) {
      const ShoeKeypoints& r = (*batched)[b];
      ASSERT_EQ(r.keypoints.size(), 40u);
      EXPECT_FALSE(r.leg_mask.empty());
      EXPECT_EQ(r.leg_mask.InFrame(frame.size()).size(), frame.size());
      // Every keypoint lies inside its crop (the crop is 1.35 x the box).
      const double side = 1.35 * std::max(boxes[b].width, boxes[b].height);
      for (const auto& k : r.keypoints) {
        EXPECT_LE(std::abs(k.px.x() - boxes[b].CenterX()), 0.5 * side + 1);
        EXPECT_LE(std::abs(k.px.y() - boxes[b].CenterY()), 0.5 * side + 1);
        EXPECT_GE(k.confidence, 0.0);
        EXPECT_LE(k.confidence, 1.0);
      }
      // A batch gives what one-by-one calls give.
      auto single = kpl->Run(frame, {boxes[b]}, {sides[b]});
      ASSERT_TRUE(single.ok());
      for (int k = 0; k < 40; ++k) EXPECT_LT(((*single)[0].keypoints[k].px - r.keypoints[k].px).norm(), 1e-3);
    }
    if (++checked == 4) break;
  }
  EXPECT_GT(checked, 0);
}

// The server's path: each row prepared on its own (a session's worker), rows of two
// frames forwarded as one batch (the batcher), each answer decoded on its own; the
// same keypoints, confidences and leg logits as Run on each frame.
TEST_F(TrainedKeyPointLoc, PreparedRowsOfTwoFramesForwardAsOneBatch) {
  std::vector<cv::Mat> frames;
  std::vector<CropRow> rows;
  for (const auto& im : ds.images) {
    if (im.shoes.empty()) continue;
    frames.push_back(cv::imread(ds.root + "/" + im.file, cv::IMREAD_COLOR));
    if (frames.size() == 2) break;
  }
  ASSERT_EQ(frames.size(), 2u);
  std::vector<std::vector<ShoeKeypoints>> expected;
  size_t f = 0;
  for (const auto& im : ds.images) {
    if (im.shoes.empty()) continue;
    std::vector<CropRow> mine;
    for (const auto& s : im.shoes) mine.push_back({frames[f], s.box_px, s.side});
    auto r = kpl->Run(mine);
    ASSERT_TRUE(r.ok()) << r.status();
    expected.push_back(*r);
    rows.insert(rows.end(), mine.begin(), mine.end());
    if (++f == 2) break;
  }
  std::vector<PreparedRow> prepared;
  std::vector<cv::Mat> inputs;
  for (const CropRow& r : rows) {
    auto p = kpl->codec().Prepare(r);
    ASSERT_TRUE(p.ok()) << p.status();
    inputs.push_back(p->input);
    prepared.push_back(*p);
  }
  auto out = kpl->Forward(inputs);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->size(), rows.size());
  size_t j = 0;
  for (const auto& frame_expected : expected) {
    for (const ShoeKeypoints& e : frame_expected) {
      const ShoeKeypoints got = kpl->codec().Decode((*out)[j], prepared[j]);
      ++j;
      for (int k = 0; k < 40; ++k) {
        EXPECT_LT((got.keypoints[k].px - e.keypoints[k].px).norm(), 1e-3);
        EXPECT_NEAR(got.keypoints[k].confidence, e.keypoints[k].confidence, 1e-5);
      }
      EXPECT_LT(cv::norm(got.leg_mask.logits, e.leg_mask.logits, cv::NORM_INF), 1e-4);
      EXPECT_EQ(got.leg_mask.footprint_px, e.leg_mask.footprint_px);
    }
  }
  // Rows of different shapes do not stack.
  cv::Mat odd;
  const int shape[] = {1, 3, 96, 96};
  odd.create(4, shape, CV_32F);
  EXPECT_FALSE(kpl->Forward({inputs[0], odd}).ok());
}

TEST_F(TrainedKeyPointLoc, ALeftShoeIsTheMirroredFrameSeenAsARightOne) {
  // The network sees right shoes only: a box taken as left is cropped mirrored and its
  // keypoints and mask are mirrored back, so it gives what the mirrored frame's box taken
  // as right gives, mirrored (the box shifted so that the two crops sample the same pixels).
  for (const auto& im : ds.images) {
    if (im.shoes.empty()) continue;
    const cv::Mat frame = cv::imread(ds.root + "/" + im.file, cv::IMREAD_COLOR);
    cv::Mat flipped;
    cv::flip(frame, flipped, 1);
    const geometry::Box2f b = im.shoes[0].box_px;
    const double s = CropFromFrame(b, 160, 1.35)(0, 0);  // crop pixels per frame pixel
    const geometry::Box2f fb{float(frame.cols - 1 - b.x - b.width + 1 / s), b.y, b.width, b.height};
    auto as_left = kpl->Run(frame, {b}, {shoe::Side::kLeft});
    auto as_right = kpl->Run(flipped, {fb}, {shoe::Side::kRight});
    ASSERT_TRUE(as_left.ok() && as_right.ok());
    // The heatmaps agree to float rounding, so every peak's value does; the smoke model's
    // heatmaps are nearly flat, so a rounding difference can move a peak to an almost
    // equal neighbour: most peaks, not all, must land on the same place.
    int same_place = 0;
    for (int k = 0; k < 40; ++k) {
      const Eigen::Vector2d p = (*as_left)[0].keypoints[k].px, q = (*as_right)[0].keypoints[k].px;
      same_place += std::abs(p.x() - (frame.cols - 1 - q.x())) < 0.1 && std::abs(p.y() - q.y()) < 0.1;
      EXPECT_NEAR((*as_left)[0].keypoints[k].confidence, (*as_right)[0].keypoints[k].confidence, 1e-3) << k;
    }
    EXPECT_GE(same_place, 34) << "of 40 keypoints where the mirrored frame's are";
    cv::Mat mask_back;
    cv::flip((*as_right)[0].leg_mask.InFrame(frame.size()), mask_back, 1);
    EXPECT_LE(cv::countNonZero((*as_left)[0].leg_mask.InFrame(frame.size()) != mask_back), 0.01 * b.width * b.height);
    return;
  }
  FAIL() << "no image with a shoe in " << ds.root;
}

TEST_F(TrainedKeyPointLoc, TakesItsCropSizeFromTheModelUnlessTold) {
  auto declared = ReadOnnxInputShape(Env("VTON_TEST_KEYPOINTLOC_ONNX"));
  ASSERT_TRUE(declared.ok()) << declared.status();
  ASSERT_EQ(declared->size(), 4u);
  EXPECT_EQ(kpl->options().input_size, (*declared)[2]);
  KeyPointLocOptions told;
  told.input_size = 128;  // an explicit size wins (the network is fully convolutional)
  auto kpl128 = KeyPointLoc::Create({Env("VTON_TEST_KEYPOINTLOC_ONNX")}, told);
  ASSERT_TRUE(kpl128.ok()) << kpl128.status();
  EXPECT_EQ((*kpl128)->options().input_size, 128);
  for (const auto& im : ds.images) {
    if (im.shoes.empty()) continue;
    const cv::Mat frame = cv::imread(ds.root + "/" + im.file, cv::IMREAD_COLOR);
    const geometry::Box2f& b = im.shoes[0].box_px;
    auto r = (*kpl128)->Run(frame, {b}, {shoe::Side::kRight});
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ((*r)[0].leg_mask.logits.rows, 32);  // 128 / stride 4
    const double side = 1.35 * std::max(b.width, b.height);
    for (const auto& k : (*r)[0].keypoints) {  // keypoints in frame pixels, inside the crop
      EXPECT_LE(std::abs(k.px.x() - b.CenterX()), 0.5 * side + 1);
      EXPECT_LE(std::abs(k.px.y() - b.CenterY()), 0.5 * side + 1);
    }
    return;
  }
  FAIL() << "no image with a shoe in " << ds.root;
}

TEST(KeyPointLoc, BadInputIsAClearError) {
  EXPECT_EQ(KeyPointLoc::Create({"/nonexistent/model.onnx"}).status().code(), absl::StatusCode::kNotFound);
  const std::string model = Env("VTON_TEST_KEYPOINTLOC_ONNX");
  if (model.empty()) GTEST_SKIP() << "run through ctest";
  auto kpl = KeyPointLoc::Create({model});
  ASSERT_TRUE(kpl.ok());
  const cv::Mat frame(100, 100, CV_8UC3, cv::Scalar::all(0));
  auto r = (*kpl)->Run(frame, {{10, 10, 0, 20}}, {shoe::Side::kRight});
  EXPECT_NE(r.status().message().find("rows[0].box_px"), std::string::npos) << r.status();
  EXPECT_FALSE((*kpl)->Run(cv::Mat(100, 100, CV_8UC1), {{10, 10, 20, 20}}, {shoe::Side::kRight}).ok());
  auto no_side = (*kpl)->Run(frame, {{10, 10, 20, 20}}, {});
  EXPECT_NE(no_side.status().message().find("0 sides for 1 boxes"), std::string::npos) << no_side.status();
}

// A detector output slice of G x G cells, all background (sigmoid ~ 0).
cv::Mat BackgroundMaps(int g) {
  const int shape[] = {5, g, g};
  cv::Mat maps(3, shape, CV_32F, cv::Scalar(0));
  for (int y = 0; y < g; ++y) {
    for (int x = 0; x < g; ++x) maps.at<float>(0, y, x) = -6;
  }
  return maps;
}

// One shoe at cell (x, y): centre logit, sub-cell offset, box size in input pixels.
void PutShoe(cv::Mat& maps, int x, int y, float logit, float ox, float oy, float w, float h) {
  maps.at<float>(0, y, x) = logit;
  maps.at<float>(1, y, x) = ox;
  maps.at<float>(2, y, x) = oy;
  maps.at<float>(3, y, x) = std::log(w / 16);
  maps.at<float>(4, y, x) = std::log(h / 16);
}

TEST(DecodeDetections, PeaksOffsetsSizesAndNms) {
  cv::Mat maps = BackgroundMaps(16);
  PutShoe(maps, 4, 5, 3.0f, 0.25f, 0.5f, 40, 24);   // the best shoe
  PutShoe(maps, 5, 5, 2.0f, 0.5f, 0.5f, 40, 24);    // a neighbour of it: not a local maximum
  PutShoe(maps, 11, 9, 1.0f, 0.5f, 0.5f, 30, 20);   // a second shoe
  DetectorOptions o;
  o.input_size = 128;  // resolved (ShoeDetector::Create reads it from the model)
  const auto d = DecodeDetections(maps, o);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_NEAR(d[0].box_px.CenterX(), (4 + 0.25) * 8, 1e-4);
  EXPECT_NEAR(d[0].box_px.CenterY(), (5 + 0.5) * 8, 1e-4);
  EXPECT_NEAR(d[0].box_px.width, 40, 1e-3);
  EXPECT_NEAR(d[0].score, 1 / (1 + std::exp(-3.0)), 1e-5);
  EXPECT_NEAR(d[1].box_px.CenterX(), 11.5 * 8, 1e-4);
  o.max_shoes = 1;
  EXPECT_EQ(DecodeDetections(maps, o).size(), 1u);

  // The grid sets the stride: 32 x 32 on the 128 input is stride 4 (the shipped head's
  // stride; it runs at 144, a 36 x 36 grid).
  cv::Mat fine = BackgroundMaps(32);
  PutShoe(fine, 9, 10, 2.0f, 0.5f, 0.25f, 16, 16);
  o.max_shoes = 4;
  const auto f = DecodeDetections(fine, o);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_NEAR(f[0].box_px.CenterX(), 9.5 * 4, 1e-4);
  EXPECT_NEAR(f[0].box_px.CenterY(), 10.25 * 4, 1e-4);
  EXPECT_NEAR(f[0].box_px.width, 16, 1e-3);  // log size 0: 16 px
  EXPECT_TRUE(DecodeDetections(fine, DetectorOptions{}).empty());  // input_size 0: unresolved
}

TEST(ReadOnnxInputShape, NamesTheFileThatIsNoModel) {
  const std::string path = ::testing::TempDir() + "/not_a_model.onnx";
  {
    std::ofstream f(path, std::ios::binary);
    f << "\xff\xff\xff not protobuf";
  }
  auto s = ReadOnnxInputShape(path);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find(path), std::string::npos) << s.status();
  EXPECT_EQ(ReadOnnxInputShape(path + ".missing").status().code(), absl::StatusCode::kNotFound);
  // A real model cut short inside its graph: malformed, not "no shape".
  const std::string model = Env("VTON_TEST_DETECTOR_ONNX");
  if (model.empty()) return;
  std::ifstream in(model, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string cut = ::testing::TempDir() + "/cut.onnx";
  {
    std::ofstream f(cut, std::ios::binary);
    f << bytes.substr(0, bytes.size() / 2);
  }
  EXPECT_FALSE(ReadOnnxInputShape(cut).ok());
}

TEST(ShoeDetector, TakesItsInputSizeFromTheModelUnlessTold) {
  const std::string model = Env("VTON_TEST_DETECTOR_ONNX");
  if (model.empty()) GTEST_SKIP() << "run through ctest (needs the smoke-trained model)";
  auto declared = ReadOnnxInputShape(model);
  ASSERT_TRUE(declared.ok()) << declared.status();
  ASSERT_EQ(declared->size(), 4u);
  auto det = ShoeDetector::Create({model});
  ASSERT_TRUE(det.ok()) << det.status();
  EXPECT_EQ((*det)->options().input_size, (*declared)[2]);
  DetectorOptions told;
  told.input_size = 160;  // an explicit size wins (the networks are fully convolutional)
  auto det160 = ShoeDetector::Create({model}, told);
  ASSERT_TRUE(det160.ok()) << det160.status();
  EXPECT_EQ((*det160)->options().input_size, 160);
}

TEST(ShoeDetector, RunsTheTrainedModelOnFramesOfAnySize) {
  const std::string model = Env("VTON_TEST_DETECTOR_ONNX"), index = Env("VTON_TEST_DATASET");
  if (model.empty() || index.empty()) GTEST_SKIP() << "run through ctest (needs the smoke-trained model)";
  DetectorOptions o;
  o.score_threshold = 0.0f;  // the smoke model is barely trained: look at every peak
  auto det = ShoeDetector::Create({model}, o);
  ASSERT_TRUE(det.ok()) << det.status();
  auto ds = dataset::LoadDataset(index);
  ASSERT_TRUE(ds.ok());
  const cv::Mat frame = cv::imread(ds->root + "/" + ds->images[0].file, cv::IMREAD_COLOR);
  cv::Mat big;
  cv::resize(frame, big, {}, 2.0, 2.0);
  auto out = (*det)->Run({frame, big});
  ASSERT_TRUE(out.ok()) << out.status();
  // The server's path (prepare, forward the batch, decode each) gives the same boxes.
  auto p0 = (*det)->codec().Prepare(frame), p1 = (*det)->codec().Prepare(big);
  ASSERT_TRUE(p0.ok() && p1.ok());
  auto raw = (*det)->Forward({p0->input, p1->input});
  ASSERT_TRUE(raw.ok()) << raw.status();
  for (int i = 0; i < 2; ++i) {
    const auto d = (*det)->codec().Decode((*raw)[i], i == 0 ? *p0 : *p1);
    ASSERT_EQ(d.size(), (*out)[i].size());
    for (size_t b = 0; b < d.size(); ++b) {
      EXPECT_NEAR(d[b].box_px.x, (*out)[i][b].box_px.x, 1e-3);
      EXPECT_NEAR(d[b].box_px.width, (*out)[i][b].box_px.width, 1e-3);
      EXPECT_NEAR(d[b].score, (*out)[i][b].score, 1e-6);
    }
  }
  ASSERT_EQ(out->size(), 2u);
  ASSERT_FALSE((*out)[0].empty());
  ASSERT_LE((*out)[0].size(), 4u);
  // The same frame at twice the size gives boxes twice the size (letterbox scaling).
  ASSERT_EQ((*out)[0].size(), (*out)[1].size());
  EXPECT_NEAR((*out)[1][0].box_px.width, 2 * (*out)[0][0].box_px.width, 0.25 * (*out)[0][0].box_px.width);
  EXPECT_FALSE((*det)->Run({cv::Mat(10, 10, CV_8UC1)}).ok());
}

TEST(SideClassifier, RunsTheTrainedModel) {
  const std::string model = Env("VTON_TEST_CLASSIFIER_ONNX"), index = Env("VTON_TEST_DATASET");
  if (model.empty() || index.empty()) GTEST_SKIP() << "run through ctest (needs the smoke-trained model)";
  auto cls = SideClassifier::Create({model});
  ASSERT_TRUE(cls.ok()) << cls.status();
  auto ds = dataset::LoadDataset(index);
  ASSERT_TRUE(ds.ok());
  for (const auto& im : ds->images) {
    if (im.shoes.empty()) continue;
    const cv::Mat frame = cv::imread(ds->root + "/" + im.file, cv::IMREAD_COLOR);
    std::vector<geometry::Box2f> boxes;
    for (const auto& s : im.shoes) boxes.push_back(s.box_px);
    auto out = (*cls)->Run(frame, boxes);
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_EQ(out->size(), boxes.size());
    // The server's path: one row prepared and decoded on its own.
    auto p = (*cls)->codec().Prepare({frame, boxes[0]});
    ASSERT_TRUE(p.ok()) << p.status();
    auto raw = (*cls)->Forward({p->input});
    ASSERT_TRUE(raw.ok()) << raw.status();
    const SidePrediction one = SideClassifierCodec::Decode((*raw)[0]);
    EXPECT_EQ(one.side, (*out)[0].side);
    EXPECT_NEAR(one.confidence, (*out)[0].confidence, 1e-5);
    for (const auto& p : *out) {
      EXPECT_GE(p.confidence, 0.5f);
      EXPECT_LE(p.confidence, 1.0f);
    }
    break;
  }
  EXPECT_NE((*cls)->Run(cv::Mat(50, 50, CV_8UC3), {{0, 0, 0, 5}}).status().message().find("rows[0].box_px"),
            std::string::npos);
}

}  // namespace
}  // namespace vton::core::inference

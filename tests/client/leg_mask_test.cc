// The client library's leg-mask decoding on what a server (or anyone between) may send.
#include "client/leg_mask.h"

#include <gtest/gtest.h>

#include <string>

namespace vton::client {
namespace {

TEST(DecodeRle, RunsOfTheFrameSizeDecodeRowMajorStartingWithZeros) {
  auto m = DecodeRle({2, 3, 1}, 3, 2);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->at<uchar>(0, 0), 0);
  EXPECT_EQ(m->at<uchar>(0, 2), 255);
  EXPECT_EQ(m->at<uchar>(1, 1), 255);
  EXPECT_EQ(m->at<uchar>(1, 2), 0);
}

TEST(DecodeRle, BadSizesAndSumsNameTheFieldAndAHugeMaskIsRefusedWithoutAllocatingIt) {
  EXPECT_NE(std::string(DecodeRle({5}, 3, 2).status().message()).find("leg_mask.rle sums to 5"), std::string::npos);
  EXPECT_FALSE(DecodeRle({0}, 0, 0).ok());
  EXPECT_FALSE(DecodeRle({6}, -3, -2).ok());
  // Two runs that sum to 100000 x 80000: refused before the 8 GB mask is made.
  const auto huge = DecodeRle({4000000000u, 4000000000u}, 100000, 80000);
  ASSERT_FALSE(huge.ok());
  EXPECT_NE(std::string(huge.status().message()).find("100000 x 80000"), std::string::npos) << huge.status();
  v1::LegMask wire;
  wire.set_width(100000);
  wire.set_height(80000);
  wire.add_rle(4000000000u);
  wire.add_rle(4000000000u);
  EXPECT_FALSE(DecodeLegMask(wire).ok());
}

}  // namespace
}  // namespace vton::client

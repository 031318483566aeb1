// Every message of vton/v1/tryon.proto survives serialization with every field set.
#include <gtest/gtest.h>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/message_differencer.h>

#include "vton/v1/tryon.grpc.pb.h"
#include "vton/v1/tryon.pb.h"

namespace vton::v1 {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// Fills every field (every oneof member in turn is covered by the tests below) with a
// value that differs from the default, recursing into sub-messages.
void FillAll(Message* m, int depth, int seed) {
  const Descriptor* d = m->GetDescriptor();
  const Reflection* r = m->GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    if (f->containing_oneof() && r->HasOneof(*m, f->containing_oneof())) continue;
    const int v = seed + i + 1;
    const int n = f->is_repeated() ? 3 : 1;
    for (int k = 0; k < n; ++k) {
      switch (f->cpp_type()) {
        case FieldDescriptor::CPPTYPE_INT32:
          f->is_repeated() ? r->AddInt32(m, f, -v - k) : r->SetInt32(m, f, -v);
          break;
        case FieldDescriptor::CPPTYPE_INT64:
          f->is_repeated() ? r->AddInt64(m, f, -v * 1000000007LL - k) : r->SetInt64(m, f, -v * 1000000007LL);
          break;
        case FieldDescriptor::CPPTYPE_UINT32:
          f->is_repeated() ? r->AddUInt32(m, f, v + k) : r->SetUInt32(m, f, v);
          break;
        case FieldDescriptor::CPPTYPE_UINT64:
          f->is_repeated() ? r->AddUInt64(m, f, v * 10000000019ULL + k) : r->SetUInt64(m, f, v * 10000000019ULL);
          break;
        case FieldDescriptor::CPPTYPE_FLOAT:
          f->is_repeated() ? r->AddFloat(m, f, v * 0.25f + k) : r->SetFloat(m, f, v * 0.25f);
          break;
        case FieldDescriptor::CPPTYPE_DOUBLE:
          f->is_repeated() ? r->AddDouble(m, f, v * 0.125 + k) : r->SetDouble(m, f, v * 0.125);
          break;
        case FieldDescriptor::CPPTYPE_BOOL:
          f->is_repeated() ? r->AddBool(m, f, true) : r->SetBool(m, f, true);
          break;
        case FieldDescriptor::CPPTYPE_ENUM: {
          const auto* e = f->enum_type();
          const auto* val = e->value(e->value_count() - 1);
          f->is_repeated() ? r->AddEnum(m, f, val) : r->SetEnum(m, f, val);
          break;
        }
        case FieldDescriptor::CPPTYPE_STRING: {
          std::string s = f->name() + "-" + std::to_string(v);
          if (f->type() == FieldDescriptor::TYPE_BYTES) s += std::string("\0\xff\x01", 3);
          f->is_repeated() ? r->AddString(m, f, s) : r->SetString(m, f, s);
          break;
        }
        case FieldDescriptor::CPPTYPE_MESSAGE:
          if (depth < 6) {
            Message* sub = f->is_repeated() ? r->AddMessage(m, f) : r->MutableMessage(m, f);
            FillAll(sub, depth + 1, v * 7 + k);
          }
          break;
      }
    }
  }
}

template <typename T>
void ExpectRoundTrip(const T& original) {
  std::string wire;
  ASSERT_TRUE(original.SerializeToString(&wire));
  T parsed;
  ASSERT_TRUE(parsed.ParseFromString(wire));
  std::string diff;
  google::protobuf::util::MessageDifferencer differ;
  differ.ReportDifferencesToString(&diff);
  EXPECT_TRUE(differ.Compare(original, parsed)) << T::descriptor()->full_name() << ": " << diff;
  EXPECT_GT(wire.size(), 0u) << T::descriptor()->full_name();
}

template <typename T>
T Filled(int seed = 0) {
  T m;
  FillAll(&m, 0, seed);
  return m;
}

TEST(ProtoRoundTrip, EveryMessageOfTheFile) {
  const auto* file = ClientMessage::descriptor()->file();
  int checked = 0;
  for (int i = 0; i < file->message_type_count(); ++i) {
    const Descriptor* d = file->message_type(i);
    std::unique_ptr<Message> m(
        google::protobuf::MessageFactory::generated_factory()->GetPrototype(d)->New());
    FillAll(m.get(), 0, i);
    std::string wire;
    ASSERT_TRUE(m->SerializeToString(&wire)) << d->full_name();
    std::unique_ptr<Message> parsed(m->New());
    ASSERT_TRUE(parsed->ParseFromString(wire)) << d->full_name();
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(*m, *parsed)) << d->full_name();
    ++checked;
  }
  EXPECT_EQ(checked, file->message_type_count());
  EXPECT_GE(checked, 20);
}

TEST(ProtoRoundTrip, BothOneofArmsOfEachEnvelope) {
  ClientMessage config;
  *config.mutable_config() = Filled<SessionConfig>(1);
  ExpectRoundTrip(config);
  EXPECT_EQ(config.msg_case(), ClientMessage::kConfig);
  ClientMessage frame;
  *frame.mutable_frame() = Filled<Frame>(2);
  ExpectRoundTrip(frame);

  SessionConfig fov = Filled<SessionConfig>(3);
  fov.set_horizontal_fov_deg(63.5);  // the other arm of the camera oneof
  EXPECT_EQ(fov.camera_case(), SessionConfig::kHorizontalFovDeg);
  ExpectRoundTrip(fov);

  ServerMessage accepted, result;
  *accepted.mutable_accepted() = Filled<SessionAccepted>(4);
  *result.mutable_result() = Filled<Result>(5);
  ExpectRoundTrip(accepted);
  ExpectRoundTrip(result);
}

TEST(ProtoRoundTrip, ResultCarriesWhatTheClientDraws) {
  Result r;
  r.set_sequence(42);
  r.mutable_status()->set_code(FRAME_DECODE_ERROR);
  r.mutable_status()->set_message("frame.jpeg: not a JPEG (first bytes 00 00)");
  Shoe* s = r.add_shoes();
  s->set_side(SIDE_RIGHT);
  for (int i = 0; i < 40; ++i) {
    Keypoint* k = s->add_keypoints();
    k->set_u(i);
    k->set_v(2 * i);
    k->set_confidence(0.5f);
  }
  for (int i = 0; i < 16; ++i) {
    s->add_gl_modelview(i);
    s->add_gl_projection(-i);
  }
  s->mutable_leg_mask()->set_width(4);
  s->mutable_leg_mask()->set_height(2);
  for (uint32_t run : {3u, 2u, 3u}) s->mutable_leg_mask()->add_rle(run);
  ExpectRoundTrip(r);
  EXPECT_EQ(s->keypoints_size(), 40);
  EXPECT_EQ(s->gl_modelview_size(), 16);
}

TEST(ProtoRoundTrip, ShoeSaysWhetherToDrawItAndWhy) {
  Result r;
  Shoe* held = r.add_shoes();
  held->set_display(POSE_DISPLAY_HELD);
  held->set_rejection(POSE_REJECTION_TOO_CLOSE);
  held->set_rejection_detail("depth 0.080 m < 0.20 m");
  Shoe* moving = r.add_shoes();  // the pose velocity, for drawing at display time
  moving->set_display(POSE_DISPLAY_SHOWN);
  moving->mutable_linear_velocity()->set_x(0.3);
  moving->mutable_angular_velocity()->set_y(-1.25);
  Shoe* hidden = r.add_shoes();
  hidden->set_display(POSE_DISPLAY_HIDDEN);
  hidden->set_rejection(POSE_REJECTION_REPROJECTION);
  ExpectRoundTrip(r);
  // A shoe from an older server (no display field) reads as UNSPECIFIED, not as SHOWN.
  EXPECT_EQ(Shoe().display(), POSE_DISPLAY_UNSPECIFIED);
  EXPECT_EQ(r.shoes(0).rejection_detail(), "depth 0.080 m < 0.20 m");
  EXPECT_DOUBLE_EQ(r.shoes(1).linear_velocity().x(), 0.3);
  EXPECT_DOUBLE_EQ(r.shoes(1).angular_velocity().y(), -1.25);
}

TEST(ProtoRoundTrip, ServiceHasTheRpcs) {
  const auto* service = TryOn::service_full_name();
  EXPECT_STREQ(service, "vton.v1.TryOn");
  const auto* sd = ClientMessage::descriptor()->file()->FindServiceByName("TryOn");
  ASSERT_NE(sd, nullptr);
  const auto* session = sd->FindMethodByName("Session");
  ASSERT_NE(session, nullptr);
  EXPECT_TRUE(session->client_streaming());
  EXPECT_TRUE(session->server_streaming());
  const auto* list = sd->FindMethodByName("ListAssets");
  ASSERT_NE(list, nullptr);
  EXPECT_FALSE(list->client_streaming() || list->server_streaming());
}

}  // namespace
}  // namespace vton::v1

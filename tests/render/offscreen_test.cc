// Real EGL (Mesa surfaceless/llvmpipe here, an EGL device where a GPU exists).
#include <GLES3/gl3.h>
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "render/egl_context.h"
#include "render/offscreen_target.h"

namespace vton::render {
namespace {

GLuint Compile(GLenum type, const char* src) {
  GLuint s = glCreateShader(type);
  glShaderSource(s, 1, &src, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  EXPECT_TRUE(ok);
  return s;
}

TEST(Offscreen, ClearsDrawsAndReadsBackTopDown) {
  auto ctx = EglContext::Create();
  ASSERT_TRUE(ctx.ok()) << ctx.status();
  EXPECT_FALSE((*ctx)->renderer().empty());
  auto target = OffscreenTarget::Create(64, 48, 4);
  ASSERT_TRUE(target.ok()) << target.status();
  glClearColor(0.0f, 0.0f, 1.0f, 1.0f);  // blue
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);

  const char* vs = "#version 300 es\nlayout(location=0) in vec2 p;\nvoid main(){gl_Position=vec4(p,0.0,1.0);}";
  const char* fs = "#version 300 es\nprecision mediump float;\nout vec4 c;\nvoid main(){c=vec4(1.0,0.0,0.0,1.0);}";
  GLuint prog = glCreateProgram();
  glAttachShader(prog, Compile(GL_VERTEX_SHADER, vs));
  glAttachShader(prog, Compile(GL_FRAGMENT_SHADER, fs));
  glLinkProgram(prog);
  glUseProgram(prog);
  // A red quad over the upper half of NDC (y > 0): the TOP half of the image.
  const float quad[] = {-1, 0, 1, 0, 1, 1, -1, 0, 1, 1, -1, 1};
  GLuint vbo = 0, vao = 0;
  glGenVertexArrays(1, &vao);
  glBindVertexArray(vao);
  glGenBuffers(1, &vbo);
  glBindBuffer(GL_ARRAY_BUFFER, vbo);
  glBufferData(GL_ARRAY_BUFFER, sizeof(quad), quad, GL_STATIC_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 0, nullptr);
  glDrawArrays(GL_TRIANGLES, 0, 6);

  auto img = (*target)->ReadBgr();
  ASSERT_TRUE(img.ok()) << img.status();
  ASSERT_EQ(img->cols, 64);
  ASSERT_EQ(img->rows, 48);
  EXPECT_EQ(img->at<cv::Vec3b>(5, 32), cv::Vec3b(0, 0, 255));   // top: red (BGR)
  EXPECT_EQ(img->at<cv::Vec3b>(42, 32), cv::Vec3b(255, 0, 0));  // bottom: blue
  glDeleteBuffers(1, &vbo);
  glDeleteVertexArrays(1, &vao);
  glDeleteProgram(prog);
}

TEST(Offscreen, BadSizeNamesTheSize) {
  auto ctx = EglContext::Create();
  ASSERT_TRUE(ctx.ok()) << ctx.status();
  auto t = OffscreenTarget::Create(0, 10);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("0x10"), std::string::npos) << t.status();
  EXPECT_FALSE(EglContext::Create({"vulkan"}).ok());
}

}  // namespace
}  // namespace vton::render

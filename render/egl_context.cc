#include "render/egl_context.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GLES3/gl3.h>
#include <spdlog/spdlog.h>

#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

#ifndef EGL_PLATFORM_SURFACELESS_MESA
#define EGL_PLATFORM_SURFACELESS_MESA 0x31DD
#endif

#if defined(__SANITIZE_ADDRESS__)
#include <dlfcn.h>
// Sanitizer builds only: a program that links this file never unloads a shared library.
// eglTerminate unloads Mesa's driver (swrast_dri.so); a few blocks it allocated while
// drawing are held only by the driver's own globals, so once it is unmapped LeakSanitizer
// reports them at exit as leaks from an "<unknown module>" (two 56-byte blocks that point
// at each other), which no suppression can name. Kept loaded, they stay reachable. This
// definition in the executable takes the place of libc's (and of ASan's interceptor) for
// every library in the process.
extern "C" int dlclose(void* /*handle*/) noexcept { return 0; }
#endif

namespace vton::render {
namespace {

std::string EglError(const char* what) {
  return absl::StrFormat("%s failed (EGL error 0x%04x)", what, eglGetError());
}

EGLDisplay DeviceDisplay() {
  auto query_devices =
      reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  auto get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  auto query_device_string =
      reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(eglGetProcAddress("eglQueryDeviceStringEXT"));
  if (!query_devices || !get_platform_display) return EGL_NO_DISPLAY;
  EGLint count = 0;
  if (!query_devices(0, nullptr, &count) || count <= 0) return EGL_NO_DISPLAY;
  std::vector<EGLDeviceEXT> devices(count);
  query_devices(count, devices.data(), &count);
  for (EGLDeviceEXT dev : devices) {
    // Mesa lists a software device too; only a real GPU counts as "device" here.
    const char* ext = query_device_string ? query_device_string(dev, EGL_EXTENSIONS) : nullptr;
    const std::string exts = ext ? ext : "";
    if (exts.find("EGL_MESA_device_software") != std::string::npos) continue;
    EGLDisplay d = get_platform_display(EGL_PLATFORM_DEVICE_EXT, dev, nullptr);
    if (d != EGL_NO_DISPLAY) return d;
  }
  return EGL_NO_DISPLAY;
}

EGLDisplay SurfacelessDisplay() {
  auto get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (!get_platform_display) return EGL_NO_DISPLAY;
  return get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
}

}  // namespace

absl::StatusOr<std::unique_ptr<EglContext>> EglContext::Create(const EglContextOptions& options) {
  if (options.platform != "auto" && options.platform != "device" &&
      options.platform != "surfaceless") {
    return absl::InvalidArgumentError(absl::StrCat("egl platform = '", options.platform,
                                                   "' (must be auto, device or surfaceless)"));
  }
  std::unique_ptr<EglContext> ctx(new EglContext());
  EGLDisplay display = EGL_NO_DISPLAY;
  if (options.platform != "surfaceless") {
    display = DeviceDisplay();
    if (display != EGL_NO_DISPLAY) ctx->platform_ = "device";
  }
  if (display == EGL_NO_DISPLAY && options.platform != "device") {
    display = SurfacelessDisplay();
    if (display != EGL_NO_DISPLAY) ctx->platform_ = "surfaceless";
  }
  if (display == EGL_NO_DISPLAY) {
    return absl::UnavailableError(absl::StrCat("no EGL display for platform '", options.platform,
                                               "' (is libegl-mesa0 installed?)"));
  }
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) return absl::UnavailableError(EglError("eglInitialize"));
  ctx->display_ = display;
  if (!eglBindAPI(EGL_OPENGL_ES_API)) return absl::UnavailableError(EglError("eglBindAPI"));
  // No window: ask for pbuffer-capable configs (the default, EGL_WINDOW_BIT, has none).
  const EGLint config_attribs[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE,
                                   EGL_OPENGL_ES3_BIT, EGL_NONE};
  EGLConfig config;
  EGLint num = 0;
  if (!eglChooseConfig(display, config_attribs, &config, 1, &num) || num < 1) {
    return absl::UnavailableError(EglError("eglChooseConfig (OpenGL ES 3)"));
  }
  const EGLint ctx_attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_NONE};
  EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, ctx_attribs);
  if (context == EGL_NO_CONTEXT) return absl::UnavailableError(EglError("eglCreateContext"));
  ctx->context_ = context;
  if (absl::Status s = ctx->MakeCurrent(); !s.ok()) return s;
  ctx->renderer_ = absl::StrCat(reinterpret_cast<const char*>(glGetString(GL_RENDERER)), ", ",
                                reinterpret_cast<const char*>(glGetString(GL_VERSION)));
  spdlog::info("EGL {}.{} on the {} platform: {}", major, minor, ctx->platform_, ctx->renderer_);
  return ctx;
}

absl::Status EglContext::MakeCurrent() {
  if (!eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) {
    return absl::UnavailableError(EglError("eglMakeCurrent (surfaceless context)"));
  }
  return absl::OkStatus();
}

EglContext::~EglContext() {
  if (display_ != nullptr) {
    eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    if (context_ != nullptr) eglDestroyContext(display_, context_);
    eglTerminate(display_);
  }
}

}  // namespace vton::render
